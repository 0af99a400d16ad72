/* Echo firmware core (see echo_core.h): packet in, same frame out, errors counted by kind. */
#include "echo_core.h"

#include <string.h>

const char *const echo_error_names[ECHO_ERR_NKINDS] = {
    "oversized", "cobs", "truncated", "crc", "version", "frame", "empty", "unknown_id", "codec"};

#if (ECHO_TX_CAP & (ECHO_TX_CAP - 1u)) != 0 || ECHO_TX_CAP < 2u * BRP_MAX_PACKET
#error "ECHO_TX_CAP must be a power of two holding two worst-case packets"
#endif

void echo_core_init(echo_core_t *c, int validate)
{
    memset(c, 0, sizeof *c);
    brp_decoder_init(&c->dec, 1, (uint8_t)BRP_PROTOCOL_VERSION);
    c->validate = validate;
}

static void tx_put(echo_core_t *c, const uint8_t *p, size_t n)
{
    size_t tail = (c->tx_head + c->tx_len) & (ECHO_TX_CAP - 1u);
    size_t first = ECHO_TX_CAP - tail;
    if (first > n)
        first = n;
    memcpy(c->tx + tail, p, first);
    memcpy(c->tx, p + first, n - first);
    c->tx_len += n;
}

/* The whole-frame check of the generated codec for the frame's kind. */
static int codec_check(echo_core_t *c, brp_kind_t kind, size_t n)
{
    switch (kind) {
    case BRP_KIND_SENSORS: return brp_sensors_decode(&c->frame.sensors, c->msgs, n);
    case BRP_KIND_ACTUATORS: return brp_actuators_decode(&c->frame.actuators, c->msgs, n);
    case BRP_KIND_TELEMETRY: return brp_telemetry_decode(&c->frame.telemetry, c->msgs, n);
    case BRP_KIND_CONTROL: return brp_control_decode(&c->frame.control, c->msgs, n);
    case BRP_KIND_UNKNOWN: break;
    }
    return BRP_ERR_UNKNOWN_ID;
}

/* One decoded packet payload: validate it and queue the reply, or count why not. */
static void on_payload(echo_core_t *c)
{
    size_t n = 0;
    brp_kind_t kind;
    int len;
    uint8_t packet[BRP_MAX_PACKET];

    c->packets++;
    if (brp_frame_unpack((uint8_t)BRP_PROTOCOL_VERSION, c->dec.payload, c->dec.payload_len,
                         c->msgs, ECHO_MAX_MSGS, &n) != BRP_OK) {
        c->errors[ECHO_ERR_FRAME]++;
        return;
    }
    if (n == 0) {
        c->errors[ECHO_ERR_EMPTY]++;
        return;
    }
    kind = brp_kind_of(c->msgs[0].id);
    if (kind == BRP_KIND_UNKNOWN) {
        c->errors[ECHO_ERR_UNKNOWN_ID]++;
        return;
    }
    if (c->validate && codec_check(c, kind, n) != BRP_OK) {
        c->errors[ECHO_ERR_CODEC]++;
        return;
    }
    /* Re-pack what was unpacked, as the Python peer does: the reply is canonical. */
    len = brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, c->msgs, n, c->payload, sizeof c->payload);
    if (len > 0)
        len = brp_packet_encode(c->payload, (size_t)len, packet, sizeof packet);
    if (len <= 0) { /* cannot happen for a frame that unpacked; counted, never silent */
        c->errors[ECHO_ERR_FRAME]++;
        return;
    }
    tx_put(c, packet, (size_t)len);
    c->echoed++;
    c->echoed_by_kind[kind]++;
}

size_t echo_core_feed(echo_core_t *c, const uint8_t *in, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        int rc;
        /* A delimiter may complete a packet: keep room for one reply before taking it. */
        if (in[i] == 0 && ECHO_TX_CAP - c->tx_len < BRP_MAX_PACKET)
            break;
        rc = brp_decoder_push(&c->dec, in[i]);
        if (rc == 1)
            on_payload(c);
        else if (rc < 0 && -rc - 1 < (int)BRP_PKT_NKINDS)
            c->errors[-rc - 1]++;
    }
    c->bytes_in += (uint32_t)i;
    return i;
}

size_t echo_core_pending(const echo_core_t *c)
{
    return c->tx_len;
}

const uint8_t *echo_core_peek(const echo_core_t *c, size_t *len)
{
    size_t run = ECHO_TX_CAP - c->tx_head;
    if (c->tx_len == 0) {
        *len = 0;
        return NULL;
    }
    *len = c->tx_len < run ? c->tx_len : run;
    return c->tx + c->tx_head;
}

void echo_core_consume(echo_core_t *c, size_t n)
{
    if (n > c->tx_len)
        n = c->tx_len;
    c->tx_head = (c->tx_head + n) & (ECHO_TX_CAP - 1u);
    c->tx_len -= n;
    c->bytes_out += (uint32_t)n;
}

uint32_t echo_core_error_total(const echo_core_t *c)
{
    uint32_t total = 0;
    int k;
    for (k = 0; k < (int)ECHO_ERR_NKINDS; k++)
        total += c->errors[k];
    return total;
}
