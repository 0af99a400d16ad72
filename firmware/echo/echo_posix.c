/* POSIX HAL of the echo firmware: a tty (a board's USB serial, one end of a pty pair) in raw
 * mode, read -> echo_core_feed -> write. All protocol work is in echo_core.c; this file is the
 * part an STM32 build replaces with a UART ISR and a main loop.
 *
 *   echo_posix [--baud N] [--rtscts] [--no-validate] [--idle-exit S] [--lifeline FD]
 *              [--stats FILE] PORT
 *
 * Exit status: 0 on SIGINT/SIGTERM, --idle-exit or the lifeline's end, 1 when the port fails
 * while running,
 * 2 on bad arguments or a port that does not open. Prints its counters as one JSON line on
 * stderr when it exits (and to --stats FILE). */
#define _DEFAULT_SOURCE /* cfmakeraw, B1000000.. */

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "echo_core.h"
#include "posix_port.h"

static volatile sig_atomic_t stop_signal;

static void on_signal(int sig)
{
    stop_signal = sig;
}

static echo_core_t core; /* static, as on the MCU */

static void usage(FILE *f)
{
    fprintf(f,
            "usage: echo_posix [--baud N] [--rtscts] [--no-validate] [--idle-exit S]\n"
            "                  [--lifeline FD] [--stats FILE] PORT\n"
            "\n"
            "Echo firmware (host build): sends every protocol frame received on PORT straight\n"
            "back, as bench/transports/echo.py does; `bench link test --port` checks it.\n"
            "Packets that fail COBS, CRC-16, version, frame unpacking or the codec's check of\n"
            "the whole frame are dropped and counted by kind.\n"
            "\n"
            "  PORT            a tty: /dev/ttyUSB0, /dev/ttyACM0, a pty slave (/dev/pts/N)\n"
            "  --baud N        line rate (default 1000000; ignored by ptys)\n"
            "  --rtscts        hardware flow control\n"
            "  --no-validate   echo any frame that unpacks and whose first id is known, without\n"
            "                  the whole-frame codec check (exactly the Python echo's rule)\n"
            "  --idle-exit S   exit 0 after S seconds without receiving a byte (default: never)\n"
            "  --lifeline FD   exit 0 when FD (a pipe the bench holds open) reaches end of file\n"
            "  --stats FILE    write the counters as JSON to FILE on exit\n"
            "  -h, --help      this help\n"
            "\n"
            "Runs until SIGINT or SIGTERM; prints its counters as JSON on stderr when it exits.\n");
}

static int fail_usage(const char *msg, const char *arg)
{
    fprintf(stderr, "echo_posix: error: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
    fprintf(stderr, "try 'echo_posix --help'\n");
    return 2;
}

static void print_stats(FILE *f, const echo_core_t *c)
{
    int k;
    fprintf(f,
            "{\"bytes_in\": %lu, \"bytes_out\": %lu, \"packets\": %lu, \"echoed\": %lu, "
            "\"echoed_by_kind\": {\"sensors\": %lu, \"actuators\": %lu, \"telemetry\": %lu, "
            "\"control\": %lu}, \"errors\": {",
            (unsigned long)c->bytes_in, (unsigned long)c->bytes_out, (unsigned long)c->packets,
            (unsigned long)c->echoed, (unsigned long)c->echoed_by_kind[BRP_KIND_SENSORS],
            (unsigned long)c->echoed_by_kind[BRP_KIND_ACTUATORS],
            (unsigned long)c->echoed_by_kind[BRP_KIND_TELEMETRY],
            (unsigned long)c->echoed_by_kind[BRP_KIND_CONTROL]);
    for (k = 0; k < (int)ECHO_ERR_NKINDS; k++)
        fprintf(f, "%s\"%s\": %lu", k ? ", " : "", echo_error_names[k],
                (unsigned long)c->errors[k]);
    fprintf(f, "}}\n");
}

/* Write every pending reply byte; 0, or -1 with errno set (EINTR: a stop signal). */
static int drain(int fd)
{
    while (echo_core_pending(&core)) {
        size_t len;
        const uint8_t *p = echo_core_peek(&core, &len);
        ssize_t w = write(fd, p, len);
        if (w < 0) {
            if (errno == EINTR && !stop_signal)
                continue;
            return -1;
        }
        echo_core_consume(&core, (size_t)w);
    }
    return 0;
}

/* 0 stopped by a signal or idle, 1 the port failed. */
static int run(int fd, const char *path, double idle_exit, int lifeline)
{
    uint8_t buf[4096];
    double last_rx = posix_now_s();
    int hung_up = 0;
    while (!stop_signal) {
        struct pollfd pfd[2];
        int rc;
        ssize_t got;
        size_t off = 0;
        pfd[0].fd = fd;
        pfd[0].events = POLLIN;
        pfd[0].revents = 0;
        pfd[1] = posix_lifeline_pollfd(lifeline);
        rc = poll(pfd, 2, 200);
        if (rc < 0) {
            if (errno == EINTR)
                continue;
            fprintf(stderr, "echo_posix: error: poll on %s: %s\n", path, strerror(errno));
            return 1;
        }
        if (posix_lifeline_cut("echo_posix", &pfd[1]))
            return 0;
        if (rc == 0 || !(pfd[0].revents & (POLLIN | POLLHUP | POLLERR))) {
            if (idle_exit > 0 && posix_now_s() - last_rx > idle_exit)
                return 0;
            continue;
        }
        got = read(fd, buf, sizeof buf);
        if (got < 0 && errno == EINTR)
            continue;
        if (got < 0 && errno == EIO) { /* a pty whose other side is closed: wait for it */
            if (!hung_up)
                fprintf(stderr, "echo_posix: %s hung up; waiting\n", path);
            hung_up = 1;
            usleep(100000);
            if (idle_exit > 0 && posix_now_s() - last_rx > idle_exit)
                return 0;
            continue;
        }
        if (got <= 0) {
            fprintf(stderr, "echo_posix: error: read from %s: %s\n", path,
                    got == 0 ? "end of file" : strerror(errno));
            return 1;
        }
        hung_up = 0;
        last_rx = posix_now_s();
        while (off < (size_t)got) {
            off += echo_core_feed(&core, buf + off, (size_t)got - off);
            if (drain(fd) != 0) {
                if (stop_signal)
                    return 0;
                fprintf(stderr, "echo_posix: error: write to %s: %s\n", path, strerror(errno));
                return 1;
            }
        }
    }
    return 0;
}

int main(int argc, char **argv)
{
    const char *port = NULL, *stats_path = NULL;
    long baud = 1000000;
    double idle_exit = 0;
    int rtscts = 0, validate = 1, lifeline = -1, i, fd, rc;
    struct sigaction sa;

    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        char *end;
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "--baud") || !strcmp(a, "--idle-exit") || !strcmp(a, "--stats") ||
                   !strcmp(a, "--lifeline")) {
            if (i + 1 >= argc)
                return fail_usage("missing value after", a);
            if (!strcmp(a, "--stats")) {
                stats_path = argv[++i];
                continue;
            }
            if (!strcmp(a, "--lifeline")) {
                lifeline = posix_lifeline_open("echo_posix", argv[++i]);
                if (lifeline < 0)
                    return 2;
                continue;
            }
            errno = 0;
            if (!strcmp(a, "--baud")) {
                baud = strtol(argv[++i], &end, 10);
                if (errno || *end || end == argv[i] || baud <= 0)
                    return fail_usage("--baud needs a positive integer, got", argv[i]);
            } else {
                idle_exit = strtod(argv[++i], &end);
                if (errno || *end || end == argv[i] || idle_exit < 0)
                    return fail_usage("--idle-exit needs a number of seconds >= 0, got", argv[i]);
            }
        } else if (!strcmp(a, "--rtscts")) {
            rtscts = 1;
        } else if (!strcmp(a, "--no-validate")) {
            validate = 0;
        } else if (a[0] == '-' && a[1] != '\0') {
            return fail_usage("unknown option", a);
        } else if (port) {
            return fail_usage("one PORT only; extra argument", a);
        } else {
            port = a;
        }
    }
    if (!port)
        return fail_usage("a PORT is required (e.g. /dev/ttyUSB0)", NULL);

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal; /* no SA_RESTART: a signal interrupts a blocked read or write */
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    echo_core_init(&core, validate);
    fd = posix_open_port("echo_posix", port, baud, rtscts);
    if (fd < 0)
        return 2;
    fprintf(stderr, "echo_posix: ready on %s at %ld baud%s\n", port, baud,
            validate ? "" : " (no codec check)");
    rc = run(fd, port, idle_exit, lifeline);
    close(fd);
    print_stats(stderr, &core);
    if (stats_path) {
        FILE *f = fopen(stats_path, "w");
        if (!f) {
            fprintf(stderr, "echo_posix: error: cannot write --stats %s: %s\n", stats_path,
                    strerror(errno));
            return rc ? rc : 1;
        }
        print_stats(f, &core);
        fclose(f);
    }
    return rc;
}
