/* The brachiator firmware on an STM32F4 (the loop's `qemu` rung; a board on `serial:PORT`):
 * the core (bra_fw.c) and the serve loop every HAL shares (bra_serve.c) over the bench's USART
 * (bra_board.h). Configuration: the blob in bra_config_slot if one was loaded, else the
 * defaults; a blob that does not apply leaves the firmware silent (the bench reports no answer
 * to HELLO) rather than run a configuration nobody asked for. */
#include "bra_board.h"
#include "bra_config_blob.h"
#include "bra_fw.h"
#include "bra_serve.h"
#include "hal.h"
#include "stm32f4.h"

extern uint8_t bra_config_slot[];
extern uint8_t bra_config_slot_end[];

static bra_fw_t fw;
static bra_config_t cfg;
static bra_serve_t serve;

/* Whatever the ring holds; else sleep until an interrupt (a byte, or the tick: the watchdog's
 * chance to run). Masked around the test so a byte cannot slip in between it and WFI. */
static long hal_read(void *ctx, uint8_t *buf, size_t cap)
{
    size_t n = usart_read(buf, cap);
    (void)ctx;
    if (n)
        return (long)n;
    irq_disable();
    if (!usart_rx_pending())
        wait_for_interrupt(); /* wakes on a pending interrupt even while masked */
    irq_enable();
    return (long)usart_read(buf, cap);
}

static int hal_write(void *ctx, const uint8_t *p, size_t n)
{
    (void)ctx;
    usart_write(p, n);
    return 0;
}

static uint64_t hal_now_us(void *ctx)
{
    (void)ctx;
    return clock_us();
}

static const bra_serve_hal_t hal = {NULL, hal_read, hal_write, hal_now_us};

int main(void)
{
    const clock_info_t *clk = clock_init();
    bra_config_default(&cfg);
    if (bra_config_apply_blob(&cfg, bra_config_slot, (size_t)(bra_config_slot_end - bra_config_slot)) < 0 ||
        bra_fw_init(&fw, &cfg) != 0)
        for (;;)
            wait_for_interrupt();
    tick_init(clk->core_hz);
    usart_init(clk->apb1_hz, BRA_UART_BAUD);
    bra_serve_init(&serve, &fw, &hal);
    bra_serve_run(&serve); /* never stops: the board's read never says so */
    return 0;
}
