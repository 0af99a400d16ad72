/* The POSIX serial port both host firmwares use (echo_posix, brachiator_fw): a tty or pty in raw
 * mode at a standard rate, the monotonic clock, and the bench's lifeline. The MCU builds replace
 * this file with a UART driver. */
#ifndef POSIX_PORT_H
#define POSIX_PORT_H

#include <poll.h>

/* Open `path` raw (8N1, no echo, no flow control unless rtscts) at `baud`, blocking reads of at
 * least one byte, input flushed. -1 after a one-line message on stderr prefixed by `prog`. */
int posix_open_port(const char *prog, const char *path, long baud, int rtscts);

/* CLOCK_MONOTONIC in seconds. */
double posix_now_s(void);

/* An open descriptor's number given as `flag`'s argument `text`, or -1 after a one-line message
 * (not a number, or not an open descriptor). */
int posix_fd_arg(const char *prog, const char *flag, const char *text);

/* The lifeline (docs/firmware.md): `--lifeline FD` is the read end of a pipe whose write end only
 * the bench holds; it reaches end of file when the bench process ends, however it ends (SIGKILL
 * too), and the program must then exit. The descriptor number from `text`, or -1 after a one-line
 * message (not a number, or not an open descriptor). */
int posix_lifeline_open(const char *prog, const char *text);

/* The lifeline's entry for a poll set; {-1, ...} (ignored by poll) without one. */
struct pollfd posix_lifeline_pollfd(int fd);

/* 1 when poll reported anything on the lifeline entry: the bench is gone (it never writes). Prints
 * the one-line notice on stderr. */
int posix_lifeline_cut(const char *prog, const struct pollfd *entry);

#endif /* POSIX_PORT_H */
