/* The POSIX serial port both host firmwares use (echo_posix, brachiator_fw): a tty or pty in raw
 * mode at a standard rate, and the monotonic clock. The MCU builds replace this file with a UART
 * driver. */
#ifndef POSIX_PORT_H
#define POSIX_PORT_H

/* Open `path` raw (8N1, no echo, no flow control unless rtscts) at `baud`, blocking reads of at
 * least one byte, input flushed. -1 after a one-line message on stderr prefixed by `prog`. */
int posix_open_port(const char *prog, const char *path, long baud, int rtscts);

/* CLOCK_MONOTONIC in seconds. */
double posix_now_s(void);

#endif /* POSIX_PORT_H */
