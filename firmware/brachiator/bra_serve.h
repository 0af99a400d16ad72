/* The serve loop every HAL of the brachiator firmware shares (docs/firmware.md): bytes in ->
 * COBS + CRC-16 packets -> bra_fw_step_wire / bra_fw_control_wire -> reply packets out, START's
 * mode (lockstep or real time) and the real-time watchdog. No I/O of its own: the HAL supplies
 * four hooks (read, write, clock, and nothing else), so the POSIX program (a pty, a tty) and the
 * bare-metal STM32 build (a USART ring buffer) run this same file. No heap, no stdio. */
#ifndef BRA_SERVE_H
#define BRA_SERVE_H

#include <stddef.h>
#include <stdint.h>

#include "bra_fw.h"
#include "brp_framing.h"

#ifdef __cplusplus
extern "C" {
#endif

/* How bra_serve_run ended: the HAL's read said stop (the exit status 0 of a host program), the
 * read failed, a write failed. */
typedef enum { BRA_SERVE_STOPPED = 0, BRA_SERVE_READ_FAILED = 1, BRA_SERVE_WRITE_FAILED = 2 }
    bra_serve_end_t;

/* read's returns besides a byte count (>= 0; 0 = nothing arrived within the HAL's short wait,
 * at most a few ms, so the watchdog is checked that often). */
#define BRA_SERVE_READ_STOP (-1L) /* end the loop: a signal, the lifeline, --idle-exit */
#define BRA_SERVE_READ_FAIL (-2L) /* the port failed (the hook has said why) */

typedef struct {
    void *ctx;
    long (*read)(void *ctx, uint8_t *buf, size_t cap);
    /* all of p[0..n) or -1 */
    int (*write)(void *ctx, const uint8_t *p, size_t n);
    /* a monotonic clock in µs: the real-time watchdog's only use of time. Lockstep frames carry
     * the bench's clock, which is the only one the core sees. */
    uint64_t (*now_us)(void *ctx);
} bra_serve_hal_t;

typedef struct {
    unsigned long bytes_in, bytes_out, sensor_frames, control_frames, other_frames, bad_frames,
        watchdog_frames;
} bra_serve_stats_t;

typedef struct {
    bra_fw_t *fw;
    const bra_serve_hal_t *hal;
    brp_decoder_t dec;
    int realtime;             /* START's mode: the watchdog runs on the HAL clock only then */
    uint64_t last_frame_us;   /* HAL clock at the last sensor frame */
    bra_serve_stats_t stats;
} bra_serve_t;

void bra_serve_init(bra_serve_t *s, bra_fw_t *fw, const bra_serve_hal_t *hal);
/* Bytes from the port: every whole packet handled and answered. 0, or -1 when a write failed. */
int bra_serve_bytes(bra_serve_t *s, const uint8_t *p, size_t n);
/* The real-time watchdog (sends the motor-off frame once it trips). 0, or -1 on a write error. */
int bra_serve_watchdog(bra_serve_t *s);
/* read -> watchdog -> bytes until read says stop or a hook fails. */
bra_serve_end_t bra_serve_run(bra_serve_t *s);

#ifdef __cplusplus
}
#endif

#endif /* BRA_SERVE_H */
