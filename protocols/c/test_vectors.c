/* The shared test vectors (brp_vectors.h, generated from protocols/vectors/ (JSON)) run against
 * the C codec and framing. Built and run by tests/test_protocol_c.py:
 *   gcc -std=c99 -Wall -Wextra -Werror -I protocols/c protocols/c/brp_framing.c protocols/c/brp_messages.c protocols/c/test_vectors.c
 * Prints one line per failure and a summary; exit status 1 if anything failed. */
#include <stdio.h>
#include <string.h>

#include "brp_framing.h"
#include "brp_messages.h"

static unsigned checks, failures;

#define CHECK(cond)                                                                          \
    do {                                                                                     \
        checks++;                                                                            \
        if (!(cond)) {                                                                       \
            failures++;                                                                      \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                           \
        }                                                                                    \
    } while (0)

/* Feed a stream byte by byte; compare the payloads and the error counts by kind. */
static void check_stream(const char *name, const uint8_t *stream, size_t n,
                         const uint8_t *const *want, const size_t *want_len, size_t nwant,
                         const uint32_t *want_err)
{
    static brp_decoder_t d;
    size_t i, got = 0;
    int k;
    brp_decoder_init(&d, 1, BRP_PROTOCOL_VERSION);
    for (i = 0; i < n; i++) {
        int rc = brp_decoder_push(&d, stream[i]);
        if (rc == 1) {
            if (got >= nwant || d.payload_len != want_len[got] ||
                memcmp(d.payload, want[got], d.payload_len) != 0) {
                failures++;
                printf("FAIL stream %s: payload %u differs\n", name, (unsigned)got);
            }
            got++;
        }
    }
    checks++;
    if (got != nwant) {
        failures++;
        printf("FAIL stream %s: %u payloads, expected %u\n", name, (unsigned)got,
               (unsigned)nwant);
    }
    for (k = 0; k < BRP_PKT_NKINDS; k++) {
        checks++;
        if (d.errors[k] != want_err[k]) {
            failures++;
            printf("FAIL stream %s: %s errors %u, expected %u\n", name, brp_pkt_error_names[k],
                   (unsigned)d.errors[k], (unsigned)want_err[k]);
        }
    }
}

#include "brp_vectors.h"

static void check_known_answers(void)
{
    static const uint8_t digits[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    uint8_t out[8];
    unsigned b, bad = 0;
    CHECK(brp_crc16(digits, sizeof digits) == 0x29B1u); /* CRC-16/IBM-3740 check value */
    for (b = 0; b < 256u; b++) { /* the const table agrees with the bitwise definition */
        uint8_t byte = (uint8_t)b;
        if (brp_crc16(&byte, 1) != brp_crc16_update(0xFFFFu, byte))
            bad++;
    }
    CHECK(bad == 0);
    CHECK(brp_cobs_encode(digits, 0, out, sizeof out) == 1 && out[0] == 1);
    CHECK(brp_kind_of(0x7ffu) == BRP_KIND_UNKNOWN);
    CHECK(brp_kind_of(BRP_SENSOR_SYNC_ID) == BRP_KIND_SENSORS && brp_is_closing(BRP_SENSOR_SYNC_ID));
    CHECK(!brp_is_closing(BRP_JOINTS_ID));
}

int main(void)
{
    check_known_answers();
    check_message_vectors();
    check_frame_vectors();
    check_serial_vectors();
    printf("%u checks, %u failures\n", checks, failures);
    return failures ? 1 : 0;
}
