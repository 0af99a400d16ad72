/* Cycles per frame of the brachiator core on a Cortex-M4F, counted under QEMU
 * (benchmarks/bench_firmware_m4.py runs it; docs/PERFORMANCE.md).
 *
 * QEMU's TIM2 counts virtual nanoseconds, and `-icount shift=0` makes one guest instruction one
 * virtual nanosecond: TIM2 differences are instruction counts. Each frame of the host benchmark's
 * swing (bench_frames.h) is built outside the counted window, then bra_fw_step (codec structs)
 * and bra_fw_step_wire (payload decode + step + both replies encoded) are counted one frame at a
 * time, less the cost of reading the counter. Prints one JSON line on the bench's USART, then
 * sleeps. */
#include "bench_frames.h"
#include "bra_board.h"
#include "bra_fw.h"
#include "hal.h"
#include "stm32f4.h"

#define FRAMES 2000u

static bra_fw_t fw;
static uint32_t step_counts[FRAMES], wire_counts[FRAMES];

static void put(const char *s)
{
    usart_write((const uint8_t *)s, strlen(s));
}

static void put_u(const char *key, uint32_t v)
{
    char buf[16], *p = buf + sizeof buf;
    *--p = '\0';
    do
        *--p = (char)('0' + v % 10u);
    while (v /= 10u);
    put(key);
    put(p);
}

static void sort(uint32_t *a, uint32_t n) /* insertion sort: 2000 entries, once */
{
    uint32_t i, j, v;
    for (i = 1; i < n; i++) {
        for (v = a[i], j = i; j > 0 && a[j - 1] > v; j--)
            a[j] = a[j - 1];
        a[j] = v;
    }
}

static uint32_t mean(const uint32_t *a, uint32_t n)
{
    uint64_t s = 0;
    uint32_t i;
    for (i = 0; i < n; i++)
        s += a[i];
    return (uint32_t)(s / n);
}

int main(void)
{
    const clock_info_t *clk = clock_init();
    bra_config_t c;
    brp_sensors_t s;
    brp_actuators_t a;
    brp_telemetry_t t;
    brp_msg_t msgs[BRP_SENSORS_NMSG];
    uint8_t payload[128], out[256];
    size_t plen, out_len;
    uint32_t k, t0, t1, overhead;
    volatile int sink = 0;
    usart_init(clk->apb1_hz, BRA_UART_BAUD);
    TIM2_PSC = 0;
    TIM2_ARR = 0xFFFFFFFFu;
    TIM2_EGR = 1u;
    TIM2_CR1 = 1u;
    t0 = TIM2_CNT;
    t1 = TIM2_CNT;
    overhead = t1 - t0;
    bench_config(&c);
    bench_start(&fw, &c);
    for (k = 0; k < FRAMES; k++) {
        bench_make_frame(&s, k + 2u);
        t0 = TIM2_CNT;
        bra_fw_step(&fw, &s, &a, &t);
        t1 = TIM2_CNT;
        step_counts[k] = t1 - t0 - overhead;
        sink += a.actuator_cmd.motor_duty;
    }
    bench_start(&fw, &c);
    for (k = 0; k < FRAMES; k++) {
        int m;
        bench_make_frame(&s, k + 2u);
        m = brp_sensors_encode(&s, msgs);
        plen = (size_t)brp_frame_pack((uint8_t)BRP_PROTOCOL_VERSION, msgs, (size_t)m, payload,
                                      sizeof payload);
        t0 = TIM2_CNT;
        sink += bra_fw_step_wire(&fw, payload, plen, out, sizeof out, &out_len);
        t1 = TIM2_CNT;
        wire_counts[k] = t1 - t0 - overhead;
    }
    put_u("{\"frames\": ", FRAMES);
    put_u(", \"step_mean\": ", mean(step_counts, FRAMES));
    put_u(", \"wire_mean\": ", mean(wire_counts, FRAMES));
    sort(step_counts, FRAMES);
    sort(wire_counts, FRAMES);
    put_u(", \"step_median\": ", step_counts[FRAMES / 2u]);
    put_u(", \"step_min\": ", step_counts[0]);
    put_u(", \"step_max\": ", step_counts[FRAMES - 1u]);
    put_u(", \"wire_median\": ", wire_counts[FRAMES / 2u]);
    put_u(", \"wire_max\": ", wire_counts[FRAMES - 1u]);
    put_u(", \"counter_overhead\": ", overhead);
    put_u(", \"state_bytes\": ", (uint32_t)sizeof(bra_fw_t));
    put_u(", \"motor_on\": ", (uint32_t)fw.st.motor_enable);
    put_u(", \"emulated\": ", (uint32_t)clk->emulated);
    put_u(", \"sink\": ", (uint32_t)(sink & 1));
    put("}\n");
    for (;;)
        wait_for_interrupt();
}
