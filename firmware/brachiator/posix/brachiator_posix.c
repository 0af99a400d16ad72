/* POSIX HAL of the brachiator firmware (the loop's `process` rung): the protocol over a serial
 * device (a board's USB serial, one end of a pty pair), COBS + CRC-16 framing as the echo
 * firmware. All estimation, control and state-machine work is in the core (bra_fw.c); this file
 * moves bytes, parses the configuration and keeps the wall-clock watchdog.
 *
 *   brachiator_fw --port DEV [--baud N] [--config FILE] [--set key=value]... [--idle-exit S]
 *                 [--lifeline FD] [--print-config]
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
#include "posix_port.h"

static volatile sig_atomic_t stop_signal;
static void on_signal(int sig) { stop_signal = sig; }

static bra_fw_t fw; /* static, as on the MCU */
static bra_config_t cfg;

static struct {
    unsigned long bytes_in, bytes_out, sensor_frames, control_frames, other_frames, bad_frames,
        watchdog_frames;
} stats;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: brachiator_fw --port DEV [--baud N] [--config FILE] [--set key=value]...\n"
            "                     [--idle-exit S] [--lifeline FD] [--print-config]\n"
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

static int write_all(int fd, const uint8_t *p, size_t n)
{
    while (n) {
        ssize_t w = write(fd, p, n);
        if (w < 0) {
            if (errno == EINTR && !stop_signal)
                continue;
            return -1;
        }
        p += w;
        n -= (size_t)w;
        stats.bytes_out += (unsigned long)w;
    }
    return 0;
}

/* Send each (u16 length, payload) record of out[0..len) as one serial packet. */
static int send_frames(int fd, const uint8_t *out, size_t len)
{
    uint8_t pkt[BRP_MAX_PACKET];
    size_t off = 0;
    while (off + 2u <= len) {
        size_t n = brp_get_u16(out + off);
        int plen = brp_packet_encode(out + off + 2u, n, pkt, sizeof pkt);
        if (plen < 0 || write_all(fd, pkt, (size_t)plen) != 0)
            return -1;
        off += 2u + n;
    }
    return 0;
}

/* One received payload; sets *realtime from START. -1 on a write error. */
static int on_payload(int fd, const uint8_t *p, size_t n, int *realtime, double *last_frame)
{
    uint8_t out[256];
    size_t out_len = 0;
    int rc;
    uint16_t id;
    if (n < 4u) {
        stats.bad_frames++;
        return 0;
    }
    id = (uint16_t)(brp_get_u16(p + 2) >> 4);
    switch (brp_kind_of(id)) {
    case BRP_KIND_SENSORS:
        rc = bra_fw_step_wire(&fw, p, n, out, sizeof out, &out_len);
        if (rc < 0) {
            stats.bad_frames++;
            return 0;
        }
        stats.sensor_frames++;
        *last_frame = posix_now_s();
        break;
    case BRP_KIND_CONTROL:
        if (id == BRP_START_ID && n >= 5u)
            *realtime = p[4] == BRP_START_START_MODE_REALTIME;
        rc = bra_fw_control_wire(&fw, p, n, out, sizeof out, &out_len);
        if (rc < 0) {
            stats.bad_frames++;
            return 0;
        }
        stats.control_frames++;
        break;
    default:
        stats.other_frames++;
        return 0;
    }
    return send_frames(fd, out, out_len);
}

static int run(int fd, const char *path, double idle_exit, int lifeline)
{
    static brp_decoder_t dec;
    uint8_t buf[4096];
    double last_rx = posix_now_s(), last_frame = posix_now_s();
    int realtime = 0, hung_up = 0;
    brp_decoder_init(&dec, 1, (uint8_t)BRP_PROTOCOL_VERSION);
    while (!stop_signal) {
        struct pollfd pfd[2];
        int rc;
        ssize_t got, i;
        pfd[0].fd = fd;
        pfd[0].events = POLLIN;
        pfd[0].revents = 0;
        pfd[1] = posix_lifeline_pollfd(lifeline);
        rc = poll(pfd, 2, 2);
        if (rc < 0) {
            if (errno == EINTR)
                continue;
            fprintf(stderr, "brachiator_fw: error: poll on %s: %s\n", path, strerror(errno));
            return 1;
        }
        if (posix_lifeline_cut("brachiator_fw", &pfd[1]))
            return 0;
        if (realtime) { /* wall-clock watchdog: frames stopped coming while running */
            uint8_t out[64];
            size_t out_len;
            double since = posix_now_s() - last_frame;
            uint32_t us = since > 4000.0 ? 4000000000u : (uint32_t)(since * 1e6);
            if (bra_fw_idle_wire(&fw, us, out, sizeof out, &out_len) > 0) {
                stats.watchdog_frames++;
                if (send_frames(fd, out, out_len) != 0)
                    return 1;
            }
        }
        if (rc == 0 || !(pfd[0].revents & (POLLIN | POLLHUP | POLLERR))) {
            if (idle_exit > 0 && posix_now_s() - last_rx > idle_exit)
                return 0;
            continue;
        }
        got = read(fd, buf, sizeof buf);
        if (got < 0 && errno == EINTR)
            continue;
        if (got == 0 || (got < 0 && errno == EIO)) { /* hung up (no writer): wait, not spin */
            if (!hung_up)
                fprintf(stderr, "brachiator_fw: %s hung up; waiting\n", path);
            hung_up = 1;
            usleep(100000);
            if (idle_exit > 0 && posix_now_s() - last_rx > idle_exit)
                return 0;
            continue;
        }
        if (got < 0) {
            fprintf(stderr, "brachiator_fw: error: read from %s: %s\n", path, strerror(errno));
            return 1;
        }
        hung_up = 0;
        last_rx = posix_now_s();
        stats.bytes_in += (unsigned long)got;
        for (i = 0; i < got; i++)
            if (brp_decoder_push(&dec, buf[i]) == 1 &&
                on_payload(fd, dec.payload, dec.payload_len, &realtime, &last_frame) != 0) {
                fprintf(stderr, "brachiator_fw: error: write to %s: %s\n", path, strerror(errno));
                return 1;
            }
    }
    return 0;
}

int main(int argc, char **argv)
{
    const char *port = NULL;
    long baud = 1000000;
    double idle_exit = 0;
    int i, fd, rc, print = 0, lifeline = -1;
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
    rc = run(fd, port, idle_exit, lifeline);
    close(fd);
    fprintf(stderr,
            "{\"bytes_in\": %lu, \"bytes_out\": %lu, \"sensor_frames\": %lu, "
            "\"control_frames\": %lu, \"other_frames\": %lu, \"bad_frames\": %lu, "
            "\"watchdog_frames\": %lu, \"state\": \"%s\", \"fault\": \"%s\"}\n",
            stats.bytes_in, stats.bytes_out, stats.sensor_frames, stats.control_frames,
            stats.other_frames, stats.bad_frames, stats.watchdog_frames,
            bra_state_names[fw.st.state], bra_fault_names[fw.st.fault]);
    return rc;
}
