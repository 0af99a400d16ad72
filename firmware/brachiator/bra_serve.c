/* See bra_serve.h. */
#include "bra_serve.h"

#include <string.h>

void bra_serve_init(bra_serve_t *s, bra_fw_t *fw, const bra_serve_hal_t *hal)
{
    memset(s, 0, sizeof *s);
    s->fw = fw;
    s->hal = hal;
    brp_decoder_init(&s->dec, 1, (uint8_t)BRP_PROTOCOL_VERSION);
    s->last_frame_us = hal->now_us(hal->ctx);
}

static int write_all(bra_serve_t *s, const uint8_t *p, size_t n)
{
    if (s->hal->write(s->hal->ctx, p, n) != 0)
        return -1;
    s->stats.bytes_out += (unsigned long)n;
    return 0;
}

/* Send each (u16 length, payload) record of out[0..len) as one serial packet, the packets of
 * one answer in one write where they fit (an actuator and a telemetry frame do): the reader
 * wakes once per answer, not once per packet. */
static int send_frames(bra_serve_t *s, const uint8_t *out, size_t len)
{
    uint8_t pkts[2u * BRP_MAX_PACKET];
    size_t off = 0, used = 0;
    while (off + 2u <= len) {
        size_t n = brp_get_u16(out + off);
        int plen;
        if (used + BRP_MAX_PACKET > sizeof pkts) {
            if (write_all(s, pkts, used) != 0)
                return -1;
            used = 0;
        }
        plen = brp_packet_encode(out + off + 2u, n, pkts + used, BRP_MAX_PACKET);
        if (plen < 0)
            return -1;
        used += (size_t)plen;
        off += 2u + n;
    }
    return used ? write_all(s, pkts, used) : 0;
}

/* One received payload. -1 on a write error. */
static int on_payload(bra_serve_t *s, const uint8_t *p, size_t n)
{
    uint8_t out[256];
    size_t out_len = 0;
    int rc;
    uint16_t id;
    if (n < 4u) {
        s->stats.bad_frames++;
        return 0;
    }
    id = (uint16_t)(brp_get_u16(p + 2) >> 4);
    switch (brp_kind_of(id)) {
    case BRP_KIND_SENSORS:
        rc = bra_fw_step_wire(s->fw, p, n, out, sizeof out, &out_len);
        if (rc < 0) {
            s->stats.bad_frames++;
            return 0;
        }
        s->stats.sensor_frames++;
        s->last_frame_us = s->hal->now_us(s->hal->ctx);
        break;
    case BRP_KIND_CONTROL:
        if (id == BRP_START_ID && n >= 5u)
            s->realtime = p[4] == BRP_START_START_MODE_REALTIME;
        rc = bra_fw_control_wire(s->fw, p, n, out, sizeof out, &out_len);
        if (rc < 0) {
            s->stats.bad_frames++;
            return 0;
        }
        s->stats.control_frames++;
        break;
    default:
        s->stats.other_frames++;
        return 0;
    }
    return send_frames(s, out, out_len);
}

int bra_serve_bytes(bra_serve_t *s, const uint8_t *p, size_t n)
{
    size_t i;
    s->stats.bytes_in += (unsigned long)n;
    for (i = 0; i < n; i++)
        if (brp_decoder_push(&s->dec, p[i]) == 1 &&
            on_payload(s, s->dec.payload, s->dec.payload_len) != 0)
            return -1;
    return 0;
}

int bra_serve_watchdog(bra_serve_t *s)
{
    uint8_t out[64];
    size_t out_len;
    uint64_t since;
    if (!s->realtime) /* lockstep: frames come when the bench is ready, however long it takes */
        return 0;
    since = s->hal->now_us(s->hal->ctx) - s->last_frame_us;
    if (bra_fw_idle_wire(s->fw, since > 4000000000u ? 4000000000u : (uint32_t)since, out,
                         sizeof out, &out_len) <= 0)
        return 0;
    s->stats.watchdog_frames++;
    return send_frames(s, out, out_len);
}

bra_serve_end_t bra_serve_run(bra_serve_t *s)
{
    uint8_t buf[512];
    for (;;) {
        long got = s->hal->read(s->hal->ctx, buf, sizeof buf);
        if (got == BRA_SERVE_READ_STOP)
            return BRA_SERVE_STOPPED;
        if (got < 0)
            return BRA_SERVE_READ_FAILED;
        if (bra_serve_watchdog(s) != 0)
            return BRA_SERVE_WRITE_FAILED;
        if (got > 0 && bra_serve_bytes(s, buf, (size_t)got) != 0)
            return BRA_SERVE_WRITE_FAILED;
    }
}
