/* The board's wiring and line settings: the one place the C and docs/pil.md both name.
 *
 * One ELF for the emulator and the boards: the bench's UART is USART2 on PA2 (TX) / PA3 (RX),
 * alternate function 7, which is the ST-LINK's virtual COM port on the Nucleo-64 boards
 * (Nucleo-F401RE, -F411RE, -F446RE) and on the STM32F407G-DISC1 (a /dev/ttyACM0 on the host).
 * QEMU's netduinoplus2 wires its n-th -serial to the SoC's n-th USART, so the bench gives it
 * `-serial null -serial <the pty>`: USART2. Line: BRA_UART_BAUD, 8 data bits, no parity, 1 stop
 * bit, no flow control (the bench's serial transport defaults, bench/transports/options.py).
 * QEMU's USART model ignores the rate; a board's USART is set from the clock it runs at. */
#ifndef BRA_BOARD_H
#define BRA_BOARD_H

#define BRA_UART_BAUD 1000000u  /* exact on a 42 or 50 MHz APB1: 42e6 / 1e6 = 42 (BRR 0x2A) */
#define BRA_UART_BASE 0x40004400u /* USART2 (APB1) */
#define BRA_UART_IRQ 38u          /* USART2 global interrupt */
#define BRA_UART_APB1ENR_BIT 17u  /* RCC_APB1ENR.USART2EN */
#define BRA_UART_TX_PIN 2u        /* PA2 */
#define BRA_UART_RX_PIN 3u        /* PA3 */
#define BRA_UART_AF 7u            /* AF7: USART1..3 */
#define BRA_UART_RX_RING 1024u    /* bytes; a power of two, > two sensor frames */

/* The SysTick rate: the HAL's clock for the real-time watchdog. */
#define BRA_TICK_HZ 1000u

#endif /* BRA_BOARD_H */
