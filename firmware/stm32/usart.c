/* The bench's USART (hal.h, bra_board.h): every received byte goes from the interrupt into a
 * ring buffer that the serve loop drains; transmit waits on TXE (the loop answers each frame
 * before it reads the next, so nothing is gained by a transmit queue). */
#include "bra_board.h"
#include "hal.h"
#include "stm32f4.h"

#define RING_MASK (BRA_UART_RX_RING - 1u)
#if (BRA_UART_RX_RING & RING_MASK) != 0
#error "BRA_UART_RX_RING must be a power of two"
#endif

/* Single producer (the interrupt writes head), single consumer (the loop writes tail);
 * free-running counters, so head - tail is the fill level. */
static struct {
    uint8_t buf[BRA_UART_RX_RING];
    volatile uint32_t head, tail, dropped;
} rx;

void USART2_IRQHandler(void)
{
    uint32_t sr;
    while ((sr = USART_SR(BRA_UART_BASE)) & (USART_SR_RXNE | USART_SR_ORE)) {
        uint8_t b = (uint8_t)USART_DR(BRA_UART_BASE); /* SR then DR also clears ORE */
        uint32_t head = rx.head;
        if (sr & USART_SR_ORE)
            rx.dropped++;
        if (!(sr & USART_SR_RXNE))
            continue;
        if (head - rx.tail >= BRA_UART_RX_RING) {
            rx.dropped++;
            continue;
        }
        rx.buf[head & RING_MASK] = b;
        __asm volatile("" ::: "memory"); /* the byte is in before head says so */
        rx.head = head + 1u;
    }
}

void usart_init(uint32_t apb1_hz, uint32_t baud)
{
    uint32_t b = BRA_UART_BASE;
    RCC_AHB1ENR |= 1u;                         /* GPIOA */
    RCC_APB1ENR |= 1u << BRA_UART_APB1ENR_BIT; /* the USART */
    barrier();
    GPIOA_MODER = (GPIOA_MODER & ~(0xFu << (2u * BRA_UART_TX_PIN))) |
                  0xAu << (2u * BRA_UART_TX_PIN); /* TX and RX (adjacent pins): alternate */
    GPIOA_OSPEEDR |= 0xFu << (2u * BRA_UART_TX_PIN);
    GPIOA_PUPDR = (GPIOA_PUPDR & ~(3u << (2u * BRA_UART_RX_PIN))) |
                  1u << (2u * BRA_UART_RX_PIN); /* RX pulled up: an idle line, not noise */
    GPIOA_AFRL = (GPIOA_AFRL & ~(0xFFu << (4u * BRA_UART_TX_PIN))) |
                 (BRA_UART_AF | BRA_UART_AF << 4) << (4u * BRA_UART_TX_PIN);
    USART_BRR(b) = (apb1_hz + baud / 2u) / baud; /* oversampling 16: mantissa.fraction */
    USART_CR1(b) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER(BRA_UART_IRQ / 32u) = 1u << (BRA_UART_IRQ % 32u);
}

size_t usart_read(uint8_t *buf, size_t cap)
{
    uint32_t tail = rx.tail, n = rx.head - tail, i;
    __asm volatile("" ::: "memory"); /* no byte read before head */
    if (n > cap)
        n = (uint32_t)cap;
    for (i = 0; i < n; i++)
        buf[i] = rx.buf[(tail + i) & RING_MASK];
    rx.tail = tail + n;
    return n;
}

int usart_rx_pending(void) { return rx.head != rx.tail; }

void usart_write(const uint8_t *p, size_t n)
{
    while (n--) {
        while (!(USART_SR(BRA_UART_BASE) & USART_SR_TXE))
            ;
        USART_DR(BRA_UART_BASE) = *p++;
    }
}

uint32_t usart_rx_dropped(void) { return rx.dropped; }
