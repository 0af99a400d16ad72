/* POSIX HAL of the brachiator firmware (the loop's `process` rung): the protocol over a serial
 * device (a board's USB serial, one end of a pty pair), COBS + CRC-16 framing as the echo
 * firmware. All estimation, control and state-machine work is in the core (bra_fw.c), the framing
 * and the watchdog in the serve loop every HAL shares (bra_serve.c); this file parses the
 * configuration and supplies the port's hooks.
 *
 *   brachiator_fw --port DEV [--baud N] [--config FILE] [--set key=value]... [--idle-exit S]
 *                 [--lifeline FD] [--ready-fd FD] [--print-config]
 *
 * Exit status: 0 on SIGINT/SIGTERM, --idle-exit or the lifeline's end, 1 when the port fails while
 * running, 2 on bad arguments, a bad configuration or a port that does not open. */
#define _DEFAULT_SOURCE /* cfmakeraw, B1000000.. */

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "bra_fw.h"
#include "bra_serve.h"
#include "posix_port.h"

static volatile sig_atomic_t stop_signal;
static void on_signal(int sig) { stop_signal = sig; }

static bra_fw_t fw; /* static, as on the MCU */
static bra_config_t cfg;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: brachiator_fw --port DEV [--baud N] [--config FILE] [--set key=value]...\n"
            "                     [--idle-exit S] [--lifeline FD] [--ready-fd FD]\n"
            "                     [--print-config]\n"
            "\n"
            "Reference brachiator firmware (host build): EKF, PFL + PID control and the\n"
            "brachiation state machine, speaking the bench protocol on DEV. Answers each sensor\n"
            "frame with one actuator frame (its seq echoed) and one telemetry frame; HELLO with\n"
            "its protocol version; HEARTBEAT with its own; START, STOP, RESET as the DBC says.\n"
            "\n"
            "  --port DEV       a tty: /dev/ttyUSB0, a pty slave (/dev/pts/N)\n"
            "  --baud N         line rate (default 1000000; ignored by ptys)\n"
            "  --config FILE    'key = value' lines (arrays: comma-separated), '#' comments\n"
            "  --set key=value  one configuration field (after --config; repeatable)\n"
            "  --idle-exit S    exit 0 after S seconds without receiving a byte\n"
            "  --lifeline FD    exit 0 when FD (a pipe the bench holds open) reaches end of file\n"
            "  --ready-fd FD    write one byte to FD and close it once DEV is open and flushed\n"
            "                   (a starter that waits for it loses no byte it sends after)\n"
            "  --print-config   print the effective configuration as key = value and exit\n"
            "  -h, --help       this help\n"
            "\n"
            "Fields, units and defaults: docs/firmware.md (or --print-config).\n");
}

static int fail(const char *msg, const char *arg)
{
    fprintf(stderr, "brachiator_fw: error: %s%s%s\n", msg, arg ? ": " : "", arg ? arg : "");
    return 2;
}

static char *trim(char *s)
{
    char *e;
    while (*s == ' ' || *s == '\t')
        s++;
    e = s + strlen(s);
    while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\n' || e[-1] == '\r'))
        *--e = '\0';
    return s;
}

/* "key = v1, v2" -> cfg; 0, or prints a message (where: "file:line" or "--set") and returns 2 */
static int assign(char *line, const char *where)
{
    char *eq = strchr(line, '='), *key, *val, *tok, *save = NULL;
    const bra_config_field_t *f;
    uint32_t i = 0;
    if (!eq) {
        fprintf(stderr, "brachiator_fw: error: %s: expected key = value\n", where);
        return 2;
    }
    *eq = '\0';
    key = trim(line);
    val = trim(eq + 1);
    f = bra_config_find(key);
    if (!f) {
        fprintf(stderr, "brachiator_fw: error: %s: unknown configuration field '%s'\n", where, key);
        return 2;
    }
    for (tok = strtok_r(val, ",", &save); tok; tok = strtok_r(NULL, ",", &save), i++) {
        char *end;
        double v;
        tok = trim(tok);
        errno = 0;
        v = strtod(tok, &end);
        if (!*tok || *end || errno || !isfinite(v)) {
            fprintf(stderr, "brachiator_fw: error: %s: %s: '%s' is not a finite number\n", where,
                    key, tok);
            return 2;
        }
        switch (bra_config_set(&cfg, key, i, v)) {
        case 0:
            break;
        case -2:
            fprintf(stderr, "brachiator_fw: error: %s: %s takes %u value(s)\n", where, key,
                    (unsigned)f->count);
            return 2;
        default:
            fprintf(stderr, "brachiator_fw: error: %s: %s: '%s' is not valid (%s)\n", where, key,
                    tok, f->type == BRA_FIELD_INT ? "an integer" : "a float");
            return 2;
        }
    }
    if (i != f->count) {
        fprintf(stderr, "brachiator_fw: error: %s: %s takes %u value(s), got %u\n", where, key,
                (unsigned)f->count, (unsigned)i);
        return 2;
    }
    return 0;
}

static int read_config(const char *path)
{
    char line[1024], where[600];
    unsigned n = 0;
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "brachiator_fw: error: cannot open config %s: %s\n", path, strerror(errno));
        return 2;
    }
    while (fgets(line, sizeof line, f)) {
        char *s, *hash;
        n++;
        if (!strchr(line, '\n') && !feof(f)) {
            fprintf(stderr, "brachiator_fw: error: %s:%u: line too long\n", path, n);
            fclose(f);
            return 2;
        }
        hash = strchr(line, '#');
        if (hash)
            *hash = '\0';
        s = trim(line);
        if (!*s)
            continue;
        snprintf(where, sizeof where, "%.500s:%u", path, n);
        if (assign(s, where)) {
            fclose(f);
            return 2;
        }
    }
    fclose(f);
    return 0;
}

static void print_config(FILE *out)
{
    size_t i;
    for (i = 0; i < bra_config_field_count(); i++) {
        const bra_config_field_t *f = bra_config_field(i);
        uint32_t k;
        fprintf(out, "%s = ", f->name);
        for (k = 0; k < f->count; k++) {
            double v;
            bra_config_get(&cfg, f->name, k, &v);
            fprintf(out, f->type == BRA_FIELD_INT ? "%s%.0f" : "%s%.9g", k ? ", " : "", v);
        }
        fprintf(out, "  # %s\n", f->unit);
    }
}

/* The POSIX hooks of the shared serve loop (bra_serve.c): a port fd, poll with a 2 ms wait, the
 * lifeline, --idle-exit and a port that hangs up (no writer: wait for one, do not spin). */
typedef struct {
    int fd, lifeline, hung_up;
    const char *path;
    double idle_exit, last_rx;
} port_t;

static long port_read(void *ctx, uint8_t *buf, size_t cap)
{
    port_t *p = ctx;
    struct pollfd pfd[2];
    ssize_t got;
    int rc;
    if (stop_signal)
        return BRA_SERVE_READ_STOP;
    pfd[0].fd = p->fd;
    pfd[0].events = POLLIN;
    pfd[0].revents = 0;
    pfd[1] = posix_lifeline_pollfd(p->lifeline);
    rc = poll(pfd, 2, 2);
    if (rc < 0) {
        if (errno == EINTR)
            return 0;
        fprintf(stderr, "brachiator_fw: error: poll on %s: %s\n", p->path, strerror(errno));
        return BRA_SERVE_READ_FAIL;
    }
    if (posix_lifeline_cut("brachiator_fw", &pfd[1]))
        return BRA_SERVE_READ_STOP;
    if (rc == 0 || !(pfd[0].revents & (POLLIN | POLLHUP | POLLERR)))
        return p->idle_exit > 0 && posix_now_s() - p->last_rx > p->idle_exit ? BRA_SERVE_READ_STOP
                                                                                : 0;
    got = read(p->fd, buf, cap);
    if (got < 0 && errno == EINTR)
        return 0;
    if (got == 0 || (got < 0 && errno == EIO)) {
        if (!p->hung_up)
            fprintf(stderr, "brachiator_fw: %s hung up; waiting\n", p->path);
        p->hung_up = 1;
        usleep(100000);
        return p->idle_exit > 0 && posix_now_s() - p->last_rx > p->idle_exit ? BRA_SERVE_READ_STOP
                                                                                : 0;
    }
    if (got < 0) {
        fprintf(stderr, "brachiator_fw: error: read from %s: %s\n", p->path, strerror(errno));
        return BRA_SERVE_READ_FAIL;
    }
    p->hung_up = 0;
    p->last_rx = posix_now_s();
    return (long)got;
}

static int port_write(void *ctx, const uint8_t *b, size_t n)
{
    const port_t *p = ctx;
    while (n) {
        ssize_t w = write(p->fd, b, n);
        if (w < 0) {
            if (errno == EINTR && !stop_signal)
                continue;
            return -1;
        }
        b += w;
        n -= (size_t)w;
    }
    return 0;
}

static uint64_t port_now_us(void *ctx)
{
    (void)ctx;
    return (uint64_t)(posix_now_s() * 1e6);
}

static int run(int fd, const char *path, double idle_exit, int lifeline)
{
    static bra_serve_t serve;
    port_t port;
    bra_serve_hal_t hal;
    bra_serve_end_t end;
    const bra_serve_stats_t *st = &serve.stats;
    port.fd = fd;
    port.lifeline = lifeline;
    port.hung_up = 0;
    port.path = path;
    port.idle_exit = idle_exit;
    port.last_rx = posix_now_s();
    hal.ctx = &port;
    hal.read = port_read;
    hal.write = port_write;
    hal.now_us = port_now_us;
    bra_serve_init(&serve, &fw, &hal);
    end = bra_serve_run(&serve);
    if (end == BRA_SERVE_WRITE_FAILED)
        fprintf(stderr, "brachiator_fw: error: write to %s: %s\n", path, strerror(errno));
    fprintf(stderr,
            "{\"bytes_in\": %lu, \"bytes_out\": %lu, \"sensor_frames\": %lu, "
            "\"control_frames\": %lu, \"other_frames\": %lu, \"bad_frames\": %lu, "
            "\"watchdog_frames\": %lu, \"state\": \"%s\", \"fault\": \"%s\"}\n",
            st->bytes_in, st->bytes_out, st->sensor_frames, st->control_frames,
            st->other_frames, st->bad_frames, st->watchdog_frames,
            bra_state_names[fw.st.state], bra_fault_names[fw.st.fault]);
    return end == BRA_SERVE_STOPPED ? 0 : 1;
}

int main(int argc, char **argv)
{
    const char *port = NULL;
    long baud = 1000000;
    double idle_exit = 0;
    int i, fd, rc, print = 0, lifeline = -1, ready = -1;
    bra_config_default(&cfg);
    /* --config first, then --set in order, whatever their position */
    for (i = 1; i < argc; i++)
        if (strcmp(argv[i], "--config") == 0) {
            if (i + 1 >= argc)
                return fail("--config needs a FILE", NULL);
            if (read_config(argv[++i]))
                return 2;
        }
    for (i = 1; i < argc; i++) {
        const char *a = argv[i];
        char *end;
        if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0) {
            usage(stdout);
            return 0;
        } else if (strcmp(a, "--config") == 0) {
            i++;
        } else if (strcmp(a, "--set") == 0) {
            char tmp[1024];
            if (i + 1 >= argc)
                return fail("--set needs key=value", NULL);
            snprintf(tmp, sizeof tmp, "%s", argv[++i]);
            if (assign(tmp, "--set"))
                return 2;
        } else if (strcmp(a, "--port") == 0) {
            if (i + 1 >= argc)
                return fail("--port needs a device", NULL);
            port = argv[++i];
        } else if (strcmp(a, "--baud") == 0) {
            if (i + 1 >= argc)
                return fail("--baud needs a number", NULL);
            baud = strtol(argv[++i], &end, 10);
            if (*end || baud <= 0)
                return fail("--baud is not a positive integer", argv[i]);
        } else if (strcmp(a, "--idle-exit") == 0) {
            if (i + 1 >= argc)
                return fail("--idle-exit needs seconds", NULL);
            idle_exit = strtod(argv[++i], &end);
            if (*end || !(idle_exit > 0) || !isfinite(idle_exit))
                return fail("--idle-exit is not a positive number", argv[i]);
        } else if (strcmp(a, "--lifeline") == 0) {
            if (i + 1 >= argc)
                return fail("--lifeline needs a file descriptor", NULL);
            lifeline = posix_lifeline_open("brachiator_fw", argv[++i]);
            if (lifeline < 0)
                return 2;
        } else if (strcmp(a, "--ready-fd") == 0) {
            if (i + 1 >= argc)
                return fail("--ready-fd needs a file descriptor", NULL);
            ready = posix_fd_arg("brachiator_fw", "--ready-fd", argv[++i]);
            if (ready < 0)
                return 2;
        } else if (strcmp(a, "--print-config") == 0) {
            print = 1;
        } else {
            return fail("unknown argument", a);
        }
    }
    rc = bra_config_check(&cfg);
    if (rc)
        return fail("configuration field out of range", bra_config_field((size_t)rc - 1)->name);
    if (print) {
        print_config(stdout);
        return 0;
    }
    if (!port)
        return fail("--port DEV is required", NULL);
    if (bra_fw_init(&fw, &cfg) != 0)
        return fail("configuration refused", NULL);
    fd = posix_open_port("brachiator_fw", port, baud, 0);
    if (fd < 0)
        return 2;
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    signal(SIGPIPE, SIG_IGN);
    fprintf(stderr, "brachiator_fw: ready on %s (protocol %u)\n", port,
            (unsigned)BRP_PROTOCOL_VERSION);
    if (ready >= 0) { /* what arrives from now on is read: the starter may talk */
        if (write(ready, "1", 1) != 1)
            fprintf(stderr, "brachiator_fw: --ready-fd %d: %s\n", ready, strerror(errno));
        close(ready);
    }
    rc = run(fd, port, idle_exit, lifeline);
    close(fd);
    return rc;
}
