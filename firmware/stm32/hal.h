/* The bare-metal HAL of the brachiator firmware on an STM32F4 (docs/pil.md): clocks, the tick,
 * the bench's USART. No heap; every buffer is static. */
#ifndef STM32_HAL_H
#define STM32_HAL_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    uint32_t core_hz, apb1_hz;
    uint32_t dev_id;  /* DBGMCU_IDCODE.DEV_ID (0x413 F405/407, 0x423/0x433 F401, 0x431 F411) */
    int emulated;     /* QEMU 7.2 models no RCC (it reads as zero): the machine's clock holds */
} clock_info_t;

/* The fastest PLL setting from the 16 MHz HSI that the part takes (no crystal needed: the
 * Nucleo boards have none by default), flash wait states and bus dividers to match; HSI alone on
 * a part it does not know. */
const clock_info_t *clock_init(void);

/* SysTick at BRA_TICK_HZ from the core clock; clock_us() counts from it (sub-tick from the
 * counter). */
void tick_init(uint32_t core_hz);
uint64_t clock_us(void);

/* The bench's USART (bra_board.h): receive interrupt into a ring buffer, blocking transmit. */
void usart_init(uint32_t apb1_hz, uint32_t baud);
/* Up to cap bytes the ring holds; 0 when it is empty. */
size_t usart_read(uint8_t *buf, size_t cap);
/* 1 when the ring holds a byte (interrupts masked by the caller: the idle test before WFI). */
int usart_rx_pending(void);
void usart_write(const uint8_t *p, size_t n);
/* Bytes lost because the ring was full or the USART overran, since reset. */
uint32_t usart_rx_dropped(void);

#endif /* STM32_HAL_H */
