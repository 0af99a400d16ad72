/* The echo core alone, fed the way an MCU main loop feeds it (byte at a time, or in bursts with
 * the reply queue full), plus a seeded fuzz of random bytes. Run by tests/test_firmware_echo.py,
 * also under ASan + UBSan (FIRMWARE_SANITIZE=ON). Prints one line per failure and a summary;
 * exit status 1 if anything failed. Only this test uses stdio; the core does not. */
#include <stdio.h>
#include <string.h>

#include "echo_core.h"

static unsigned checks, failures;

#define CHECK(cond)                                                                          \
    do {                                                                                     \
        checks++;                                                                            \
        if (!(cond)) {                                                                       \
            failures++;                                                                      \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                           \
        }                                                                                    \
    } while (0)

static echo_core_t core;
static uint8_t out[1u << 20];
static size_t out_len;

static uint32_t rng_state = 12345u;
static uint32_t rnd(void) /* xorshift32: reproducible, no libc rand() */
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

/* Drain at most max bytes per peek (small values force the ring to wrap). */
static void drain(size_t max)
{
    size_t len;
    const uint8_t *p;
    while ((p = echo_core_peek(&core, &len)) != NULL) {
        if (len > max)
            len = max;
        CHECK(out_len + len <= sizeof out);
        if (out_len + len > sizeof out)
            return;
        memcpy(out + out_len, p, len);
        out_len += len;
        echo_core_consume(&core, len);
    }
    CHECK(echo_core_pending(&core) == 0);
}

/* Feed everything as a main loop would: feed, drain whenever the core stops taking bytes. */
static void feed_all(const uint8_t *in, size_t n, size_t chunk, size_t drain_max)
{
    size_t off = 0;
    while (off < n) {
        size_t want = n - off < chunk ? n - off : chunk;
        size_t took = echo_core_feed(&core, in + off, want);
        CHECK(echo_core_pending(&core) <= ECHO_TX_CAP);
        off += took;
        if (took < want || echo_core_pending(&core) > ECHO_TX_CAP / 2)
            drain(drain_max);
    }
    drain(drain_max);
}

static void sensors_frame(uint32_t seq, brp_sensors_t *f)
{
    memset(f, 0, sizeof *f);
    f->imu1_gyro.imu1_gx = (int16_t)(seq & 0x7fff);
    f->imu2_acc.imu2_az = -1000;
    f->joints.enc_counts = -(int32_t)seq;
    f->joints.pot_adc = (uint16_t)(seq % 4096u);
    f->line_ir.ir_adc = 4095;
    f->sensor_sync.seq = seq;
    f->sensor_sync.bench_time_us = seq * 1000u;
}

/* A packet of one sensors frame, built with the C codec; returns its length. */
static size_t sensors_packet(uint32_t seq, uint8_t *buf, size_t cap)
{
    brp_sensors_t f;
    brp_msg_t msgs[BRP_SENSORS_NMSG];
    uint8_t payload[BRP_MAX_PAYLOAD];
    int n, len;
    sensors_frame(seq, &f);
    n = brp_sensors_encode(&f, msgs);
    CHECK(n == (int)BRP_SENSORS_NMSG);
    len = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, (size_t)n, payload, sizeof payload);
    CHECK(len > 0);
    len = brp_packet_encode(payload, (size_t)len, buf, cap);
    CHECK(len > 0);
    return len > 0 ? (size_t)len : 0;
}

static void test_byte_at_a_time(void)
{
    uint8_t pkt[BRP_MAX_PACKET];
    size_t n = sensors_packet(7, pkt, sizeof pkt), i;
    echo_core_init(&core, 1);
    out_len = 0;
    for (i = 0; i < n; i++) { /* as a UART RX interrupt would */
        CHECK(echo_core_feed(&core, pkt + i, 1) == 1);
        CHECK(echo_core_pending(&core) == (i + 1 == n ? n : 0));
    }
    drain(ECHO_TX_CAP);
    CHECK(out_len == n && memcmp(out, pkt, n) == 0);
    CHECK(core.echoed == 1 && core.echoed_by_kind[BRP_KIND_SENSORS] == 1);
    CHECK(echo_core_error_total(&core) == 0);
}

/* 200 packets in one burst: the core stops taking bytes when the queue is nearly full, and
 * every reply comes out, in order, through a ring drained 7 bytes at a time. */
static void test_backpressure_and_wrap(void)
{
    static uint8_t in[200 * BRP_MAX_PACKET];
    size_t n = 0, took;
    uint32_t k;
    for (k = 0; k < 200; k++)
        n += sensors_packet(1000 + k, in + n, sizeof in - n);
    echo_core_init(&core, 1);
    out_len = 0;
    took = echo_core_feed(&core, in, n);
    CHECK(took < n); /* refused the rest instead of overflowing */
    CHECK(echo_core_pending(&core) <= ECHO_TX_CAP);
    drain(7);
    feed_all(in + took, n - took, n, 7);
    CHECK(out_len == n && memcmp(out, in, n) == 0);
    CHECK(core.echoed == 200 && echo_core_error_total(&core) == 0);
    CHECK(core.bytes_in == n && core.bytes_out == n);
}

static void expect_error(const uint8_t *payload, size_t len, echo_error_t kind, int validate)
{
    uint8_t pkt[BRP_MAX_PACKET];
    int n = brp_packet_encode(payload, len, pkt, sizeof pkt);
    CHECK(n > 0);
    echo_core_init(&core, validate);
    out_len = 0;
    feed_all(pkt, (size_t)n, (size_t)n, ECHO_TX_CAP);
    if (core.errors[kind] != 1 || out_len != 0)
        printf("  kind %s: errors %u, %u bytes echoed\n", echo_error_names[kind],
               (unsigned)core.errors[kind], (unsigned)out_len);
    CHECK(core.errors[kind] == 1 && echo_core_error_total(&core) == 1 && out_len == 0);
}

static void test_error_kinds(void)
{
    brp_sensors_t f;
    brp_msg_t msgs[BRP_SENSORS_NMSG + 1];
    uint8_t payload[BRP_MAX_PAYLOAD];
    uint8_t raw[600];
    int len;
    size_t i;

    sensors_frame(3, &f);
    brp_sensors_encode(&f, msgs);
    /* missing the closing message: a frame, but not a whole sensors frame */
    len = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, BRP_SENSORS_NMSG - 1, payload,
                         sizeof payload);
    expect_error(payload, (size_t)len, ECHO_ERR_CODEC, 1);
    /* ... which the lenient mode (the Python peer's rule) echoes */
    {
        uint8_t pkt[BRP_MAX_PACKET];
        int n = brp_packet_encode(payload, (size_t)len, pkt, sizeof pkt);
        echo_core_init(&core, 0);
        out_len = 0;
        feed_all(pkt, (size_t)n, (size_t)n, ECHO_TX_CAP);
        CHECK(out_len == (size_t)n && memcmp(out, pkt, (size_t)n) == 0);
    }
    /* out of range: pot_adc 4096 */
    msgs[6].data[4] = 0x00;
    msgs[6].data[5] = 0x10;
    len = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, BRP_SENSORS_NMSG, payload,
                         sizeof payload);
    expect_error(payload, (size_t)len, ECHO_ERR_CODEC, 1);
    /* unknown first id */
    msgs[0].id = 0x7ff;
    len = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, 1, payload, sizeof payload);
    expect_error(payload, (size_t)len, ECHO_ERR_UNKNOWN_ID, 0);
    /* empty frame, a count larger than the messages, a wrong version */
    payload[0] = (uint8_t)BRP_PROTOCOL_VERSION;
    payload[1] = 0;
    expect_error(payload, 2, ECHO_ERR_EMPTY, 1);
    payload[1] = 3;
    expect_error(payload, 2, ECHO_ERR_FRAME, 1);
    payload[0] = (uint8_t)(BRP_PROTOCOL_VERSION + 1u);
    expect_error(payload, 2, ECHO_ERR_VERSION, 1);
    expect_error(payload, 1, ECHO_ERR_TRUNCATED, 1);

    /* a flipped byte: CRC; a code byte past the end: COBS; no delimiter for too long */
    {
        uint8_t pkt[BRP_MAX_PACKET];
        size_t n = sensors_packet(9, pkt, sizeof pkt);
        pkt[20] ^= 0x01;
        if (pkt[20] == 0)
            pkt[20] = 0x55;
        echo_core_init(&core, 1);
        out_len = 0;
        feed_all(pkt, n, n, ECHO_TX_CAP);
        CHECK(core.errors[ECHO_ERR_CRC] + core.errors[ECHO_ERR_COBS] == 1 && out_len == 0);
    }
    raw[0] = 0x20;
    raw[1] = 0x01;
    raw[2] = 0x00;
    echo_core_init(&core, 1);
    feed_all(raw, 3, 3, ECHO_TX_CAP);
    CHECK(core.errors[ECHO_ERR_COBS] == 1);
    for (i = 0; i < sizeof raw; i++)
        raw[i] = 0x42;
    raw[sizeof raw - 1] = 0;
    echo_core_init(&core, 1);
    feed_all(raw, sizeof raw, sizeof raw, ECHO_TX_CAP);
    CHECK(core.errors[ECHO_ERR_OVERSIZED] == 1 && echo_core_error_total(&core) == 1);
}

/* Random bytes (a quarter of them 0x00) in random chunks: every reply is a packet that decodes
 * to a whole frame, and a valid packet after the noise is echoed. */
static void test_fuzz(void)
{
    static uint8_t noise[200000];
    static brp_decoder_t check;
    uint8_t pkt[BRP_MAX_PACKET + 1];
    size_t i, off = 0, n, good = 0;
    for (i = 0; i < sizeof noise; i++) {
        uint32_t r = rnd();
        noise[i] = (r & 3u) == 0 ? 0 : (uint8_t)(r >> 8);
    }
    for (i = 0; i + 100 < sizeof noise; i += 997u + (rnd() % 3000u)) { /* real packets inside */
        n = sensors_packet((uint32_t)i, pkt, sizeof pkt);
        memcpy(noise + i, pkt, n);
    }
    for (int validate = 0; validate < 2; validate++) {
        echo_core_init(&core, validate);
        out_len = 0;
        off = 0;
        while (off < sizeof noise) {
            size_t chunk = 1u + rnd() % 700u;
            if (chunk > sizeof noise - off)
                chunk = sizeof noise - off;
            feed_all(noise + off, chunk, chunk, 1u + rnd() % 300u);
            off += chunk;
        }
        brp_decoder_init(&check, 1, (uint8_t)BRP_PROTOCOL_VERSION);
        good = 0;
        for (i = 0; i < out_len; i++) {
            int rc = brp_decoder_push(&check, out[i]);
            CHECK(rc >= 0);
            if (rc == 1) {
                brp_msg_t msgs[ECHO_MAX_MSGS];
                size_t nm;
                CHECK(brp_frame_unpack((uint8_t)BRP_PROTOCOL_VERSION, check.payload,
                                       check.payload_len, msgs, ECHO_MAX_MSGS, &nm) == BRP_OK);
                CHECK(nm > 0 && brp_kind_of(msgs[0].id) != BRP_KIND_UNKNOWN);
                good++;
            }
        }
        CHECK(good == core.echoed && good > 20);
        CHECK(core.packets == core.echoed + core.errors[ECHO_ERR_FRAME] +
                                  core.errors[ECHO_ERR_EMPTY] + core.errors[ECHO_ERR_UNKNOWN_ID] +
                                  core.errors[ECHO_ERR_CODEC]);
        /* resynchronised: a delimiter, then a packet, comes back unchanged */
        out_len = 0;
        pkt[0] = 0;
        n = sensors_packet(424242, pkt + 1, sizeof pkt - 1) + 1;
        feed_all(pkt, n, n, ECHO_TX_CAP);
        CHECK(out_len == n - 1 && memcmp(out, pkt + 1, n - 1) == 0);
    }
}

int main(void)
{
    test_byte_at_a_time();
    test_backpressure_and_wrap();
    test_error_kinds();
    test_fuzz();
    printf("echo core: %u checks, %u failures; sizeof(echo_core_t) = %u bytes\n", checks,
           failures, (unsigned)sizeof(echo_core_t));
    return failures ? 1 : 0;
}
