/* my_fw: this team's firmware, host build for the HIL bench (`bench run-suite ... --firmware
 * "exec:./build/my_fw --port {port} {set}"`).
 *
 * Our own HAL around the bench's reference core (estimator, control, state machine: copied from
 * the installed bench by `bench c-sources`, see the Makefile): a serial port in raw mode, the
 * bench protocol's framing (COBS + CRC-16), and the configuration the scenario passes as
 * `--set name=value` pairs. On the robot the same core runs behind a UART interrupt instead.
 *
 *   my_fw --port DEV [--set name=value]...
 *
 * Built with -DBROKEN_GAIN (`make broken`): the elbow's PID gain is negated, the bug the HIL suite
 * exists to catch. Exit status: 0 on SIGTERM/SIGINT, 1 when the port fails, 2 on bad arguments. */
#define _DEFAULT_SOURCE /* cfmakeraw */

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

#include "bra_fw.h"

static volatile sig_atomic_t stop;
static void on_signal(int sig) { stop = sig; }

static bra_fw_t fw; /* static, as on the MCU */
static bra_config_t cfg;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* "name=v1,v2" into cfg; 0 or -1 (a message said why) */
static int set_field(char *arg)
{
    char *eq = strchr(arg, '='), *tok, *save = NULL;
    uint32_t i = 0;
    if (!eq) {
        fprintf(stderr, "my_fw: error: --set %s: expected name=value\n", arg);
        return -1;
    }
    *eq = '\0';
    for (tok = strtok_r(eq + 1, ",", &save); tok; tok = strtok_r(NULL, ",", &save), i++) {
        char *end;
        double v = strtod(tok, &end);
        if (end == tok || *end || bra_config_set(&cfg, arg, i, v) != 0) {
            fprintf(stderr, "my_fw: error: --set %s: '%s' refused\n", arg, tok);
            return -1;
        }
    }
    return 0;
}

static int open_port(const char *path)
{
    struct termios tio;
    int fd = open(path, O_RDWR | O_NOCTTY);
    if (fd < 0 || tcgetattr(fd, &tio) != 0) {
        fprintf(stderr, "my_fw: error: cannot open %s: %s\n", path, strerror(errno));
        return -1;
    }
    cfmakeraw(&tio);
    tcsetattr(fd, TCSANOW, &tio);
    return fd;
}

/* Send each (u16 length, payload) record the core wrote as one framed packet. */
static int send_all(int fd, const uint8_t *out, size_t len)
{
    uint8_t pkt[BRP_MAX_PACKET];
    size_t off = 0;
    while (off + 2u <= len) {
        size_t n = brp_get_u16(out + off);
        int plen = brp_packet_encode(out + off + 2u, n, pkt, sizeof pkt), sent = 0;
        while (plen > 0 && sent < plen) {
            ssize_t w = write(fd, pkt + sent, (size_t)(plen - sent));
            if (w < 0 && errno != EINTR)
                return -1;
            sent += w > 0 ? (int)w : 0;
        }
        off += 2u + n;
    }
    return 0;
}

/* One whole payload from the bench: sensor frames to the core's step, control frames (HELLO,
 * START, STOP...) to its control handler; their answers go back on the port. */
static int on_payload(int fd, const uint8_t *p, size_t n, double *last_sensors, int *realtime)
{
    uint8_t out[256];
    size_t out_len = 0;
    uint16_t id;
    int kind;
    if (n < 4u)
        return 0;
    id = (uint16_t)(brp_get_u16(p + 2) >> 4);
    kind = brp_kind_of(id);
    if (id == BRP_START_ID && n >= 5u) /* lockstep: the bench's clock; realtime: the wall's */
        *realtime = p[4] == BRP_START_START_MODE_REALTIME;
    if (kind == BRP_KIND_SENSORS) {
        *last_sensors = now_s();
        if (bra_fw_step_wire(&fw, p, n, out, sizeof out, &out_len) < 0)
            return 0;
    } else if (kind == BRP_KIND_CONTROL) {
        if (bra_fw_control_wire(&fw, p, n, out, sizeof out, &out_len) < 0)
            return 0;
    } else {
        return 0;
    }
    return send_all(fd, out, out_len);
}

int main(int argc, char **argv)
{
    static brp_decoder_t dec;
    const char *port = NULL;
    double last_sensors = now_s();
    int i, fd, realtime = 0;
    bra_config_default(&cfg);
    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--port") == 0 && i + 1 < argc)
            port = argv[++i];
        else if (strcmp(argv[i], "--set") == 0 && i + 1 < argc) {
            if (set_field(argv[++i]))
                return 2;
        } else {
            fprintf(stderr, "usage: my_fw --port DEV [--set name=value]...\n");
            return 2;
        }
    }
#ifdef BROKEN_GAIN
    cfg.pid_gain = -cfg.pid_gain; /* the sign error of the deliberately broken build */
#endif
    if (!port || bra_config_check(&cfg) != 0 || bra_fw_init(&fw, &cfg) != 0) {
        fprintf(stderr, "my_fw: error: %s\n", port ? "configuration refused" : "--port DEV is required");
        return 2;
    }
    if ((fd = open_port(port)) < 0)
        return 2;
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    brp_decoder_init(&dec, 1, (uint8_t)BRP_PROTOCOL_VERSION);
    fprintf(stderr, "my_fw: ready on %s\n", port);
    while (!stop) {
        uint8_t buf[4096], out[64];
        size_t out_len = 0;
        struct pollfd pfd = {fd, POLLIN, 0};
        ssize_t got, k;
        double quiet = now_s() - last_sensors;
        /* in real time, silence on the link is the core's watchdog fault (lockstep waits) */
        if (realtime && bra_fw_idle_wire(&fw, quiet > 4000.0 ? 4000000000u : (uint32_t)(quiet * 1e6), out,
                             sizeof out, &out_len) > 0 && send_all(fd, out, out_len) != 0)
            return 1;
        if (poll(&pfd, 1, 2) <= 0)
            continue;
        got = read(fd, buf, sizeof buf);
        if (got < 0 && errno == EINTR)
            continue;
        if (got <= 0) { /* the bench closed its end: wait for it (it ends us with SIGTERM) */
            usleep(100000);
            continue;
        }
        for (k = 0; k < got; k++)
            if (brp_decoder_push(&dec, buf[k]) == 1 &&
                on_payload(fd, dec.payload, dec.payload_len, &last_sensors, &realtime) != 0) {
                fprintf(stderr, "my_fw: error: write to %s: %s\n", port, strerror(errno));
                return 1;
            }
    }
    close(fd);
    return 0;
}
