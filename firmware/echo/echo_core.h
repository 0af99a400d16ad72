/* Echo firmware core: the protocol side of an echo peer, with no I/O.
 *
 * Feed it the bytes a UART received; it decodes serial packets (protocols/c brp_decoder),
 * unpacks each frame, checks it with the generated codec, and queues the same frame, re-packed,
 * as a reply packet. The HAL drains the reply bytes to the UART whenever it can.
 *
 * Written for an MCU main loop: no malloc, no stdio, fixed buffers inside echo_core_t (about
 * 3.5 kB, so give it static storage), nothing blocks. One echo_core_t per link; not re-entrant:
 * an ISR should push bytes into a ring buffer that the main loop feeds from.
 *
 * What it answers (same as bench/transports/echo.py over serial): every packet that decodes
 * (COBS, CRC-16, version), unpacks into >= 1 message, and whose first message id is known, is
 * sent back as COBS(frames.pack(msgs) + CRC) 0x00 -- byte for byte what the Python peer sends.
 * With validate on (the default) it is stricter: the frame must also decode as a whole frame of
 * its kind (all messages of the kind, once each, signals in range), else it is dropped and
 * counted; the link test's sensor frames always pass.
 */
#ifndef ECHO_CORE_H
#define ECHO_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "brp_framing.h"
#include "brp_messages.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Messages one payload can hold: each costs at least its 2-byte header. */
#define ECHO_MAX_MSGS ((BRP_MAX_PAYLOAD - BRP_FRAME_HEADER) / BRP_MSG_OVERHEAD)
/* Reply queue: a power of two holding at least two worst-case packets. */
#define ECHO_TX_CAP 1024u

/* Why a packet was not echoed. The first BRP_PKT_NKINDS are the packet decoder's kinds
 * (oversized, cobs, truncated, crc, version); the rest are frame-level checks. */
typedef enum {
    ECHO_ERR_OVERSIZED = BRP_PKT_OVERSIZED,
    ECHO_ERR_COBS = BRP_PKT_COBS,
    ECHO_ERR_TRUNCATED = BRP_PKT_TRUNCATED,
    ECHO_ERR_CRC = BRP_PKT_CRC,
    ECHO_ERR_VERSION = BRP_PKT_VERSION,
    ECHO_ERR_FRAME = BRP_PKT_NKINDS, /* the payload does not unpack into messages */
    ECHO_ERR_EMPTY,                  /* a frame of zero messages */
    ECHO_ERR_UNKNOWN_ID,             /* first message id is not in the protocol */
    ECHO_ERR_CODEC,                  /* not a whole, valid frame of its kind (validate on) */
    ECHO_ERR_NKINDS
} echo_error_t;

extern const char *const echo_error_names[ECHO_ERR_NKINDS];

typedef struct {
    brp_decoder_t dec;
    int validate;
    brp_msg_t msgs[ECHO_MAX_MSGS];
    union { /* scratch for the codec check */
        brp_sensors_t sensors;
        brp_actuators_t actuators;
        brp_telemetry_t telemetry;
        brp_control_t control;
    } frame;
    uint8_t payload[BRP_MAX_PAYLOAD];
    uint8_t tx[ECHO_TX_CAP]; /* ring of reply bytes */
    size_t tx_head, tx_len;
    uint32_t bytes_in, bytes_out, packets, echoed;
    uint32_t echoed_by_kind[4]; /* indexed by brp_kind_t */
    uint32_t errors[ECHO_ERR_NKINDS];
} echo_core_t;

void echo_core_init(echo_core_t *c, int validate);

/* Consume received bytes; returns how many were taken. Fewer than n only when the reply queue
 * cannot hold another worst-case packet: drain it (echo_core_peek/consume) and feed the rest.
 * This is the firmware's flow control: no reply is ever dropped. */
size_t echo_core_feed(echo_core_t *c, const uint8_t *in, size_t n);

/* Reply bytes waiting to go out. */
size_t echo_core_pending(const echo_core_t *c);
/* The next contiguous run of reply bytes (for a write() or a DMA transfer); *len may be less
 * than echo_core_pending() when the ring wraps. NULL and *len = 0 when nothing is pending. */
const uint8_t *echo_core_peek(const echo_core_t *c, size_t *len);
/* Mark n bytes (n <= the length peek gave) as sent. */
void echo_core_consume(echo_core_t *c, size_t n);

/* Total packets not echoed, all kinds. */
uint32_t echo_core_error_total(const echo_core_t *c);

#ifdef __cplusplus
}
#endif

#endif /* ECHO_CORE_H */
