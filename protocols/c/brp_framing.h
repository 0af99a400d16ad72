/* Byte framing of the brachiator bench protocol (hand-written; the message codec is generated
 * into brp_messages.h). Mirrors protocols/frames.py, cobs.py, crc16.py and serial_framing.py.
 *
 * Frame payload:  version:u8 count:u8 { id_dlc:u16 LE (id << 4 | dlc), data[dlc] } * count
 * Serial packet:  COBS(payload + CRC-16/IBM-3740 big-endian) 0x00
 * No allocation, no recursion; fits an STM32 UART interrupt handler (brp_decoder_push).
 */
#ifndef BRP_FRAMING_H
#define BRP_FRAMING_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define BRP_MAX_DLC 8u
#define BRP_MAX_ID 0x7ffu
#define BRP_FRAME_HEADER 2u
#define BRP_MSG_OVERHEAD 2u
#define BRP_MAX_MESSAGES 255u
#define BRP_MAX_PAYLOAD 256u
#define BRP_CRC_SIZE 2u
#define BRP_COBS_MAX(n) ((n) + 1u + (n) / 254u)
#define BRP_MAX_ENCODED BRP_COBS_MAX(BRP_MAX_PAYLOAD + BRP_CRC_SIZE)
#define BRP_MAX_PACKET (BRP_MAX_ENCODED + 1u)

/* Results; the names match the Python FrameError/DecodeError kinds. */
#define BRP_OK 0
#define BRP_ERR_LENGTH (-1)
#define BRP_ERR_RANGE (-2)
#define BRP_ERR_VERSION (-3)
#define BRP_ERR_TRUNCATED (-4)
#define BRP_ERR_UNKNOWN_ID (-5)
#define BRP_ERR_MISSING (-6)
#define BRP_ERR_DUPLICATE (-7)
#define BRP_ERR_MIXED (-8)
#define BRP_ERR_SPACE (-9)

typedef struct {
    uint16_t id;
    uint8_t dlc;
    uint8_t data[BRP_MAX_DLC];
} brp_msg_t;

static inline void brp_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static inline void brp_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static inline uint16_t brp_get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (p[1] << 8));
}

static inline uint32_t brp_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

/* two's complement without implementation-defined conversions */
static inline int8_t brp_s8(uint8_t u) { return u < 0x80u ? (int8_t)u : (int8_t)(-(int)(0x100u - u)); }
static inline int16_t brp_s16(uint16_t u)
{
    return u < 0x8000u ? (int16_t)u : (int16_t)(-(int32_t)(0x10000ul - u));
}
static inline int32_t brp_s32(uint32_t u)
{
    return u < 0x80000000ul ? (int32_t)u : (int32_t)(-(int64_t)(0x100000000ull - u));
}

/* CRC-16/IBM-3740 ("CCITT-FALSE"): poly 0x1021, init 0xFFFF, no reflection, no xorout. */
uint16_t brp_crc16(const uint8_t *data, size_t n);
uint16_t brp_crc16_update(uint16_t crc, uint8_t byte);

/* COBS; encode returns the encoded length (0 if cap is too small), decode the decoded length
 * or -1 (zero byte inside, code running past the end, or cap too small). */
size_t brp_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);
int brp_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* Frame payloads: pack returns the payload length or a BRP_ERR_*; unpack fills msgs[0..*n). */
int brp_frame_pack(uint8_t version, const brp_msg_t *msgs, size_t n, uint8_t *out, size_t cap);
int brp_frame_unpack(uint8_t version, const uint8_t *p, size_t len, brp_msg_t *msgs, size_t max,
                     size_t *n);

/* One serial packet (delimiter included); returns its length or BRP_ERR_SPACE/LENGTH. */
int brp_packet_encode(const uint8_t *payload, size_t len, uint8_t *out, size_t cap);

typedef enum {
    BRP_PKT_OVERSIZED = 0,
    BRP_PKT_COBS,
    BRP_PKT_TRUNCATED,
    BRP_PKT_CRC,
    BRP_PKT_VERSION,
    BRP_PKT_NKINDS
} brp_pkt_error_t;

extern const char *const brp_pkt_error_names[BRP_PKT_NKINDS];

typedef struct {
    uint8_t buf[BRP_MAX_ENCODED];
    size_t len;
    int discarding;
    int check_version;
    uint8_t version;
    uint8_t payload[BRP_MAX_ENCODED]; /* valid payload_len bytes after a push returned 1 */
    size_t payload_len;
    uint32_t errors[BRP_PKT_NKINDS];
    uint32_t packets;
} brp_decoder_t;

void brp_decoder_init(brp_decoder_t *d, int check_version, uint8_t version);
/* Feed one byte: 1 = a packet is ready in d->payload, 0 = nothing yet, -(1 + kind) = a bad
 * packet was dropped (and counted in d->errors[kind]). Never blocks; resyncs on 0x00. */
int brp_decoder_push(brp_decoder_t *d, uint8_t byte);

#ifdef __cplusplus
}
#endif

#endif /* BRP_FRAMING_H */
