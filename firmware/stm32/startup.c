/* Reset, vector table and the C run-time start of the STM32F405 image (stm32f405.ld): .data
 * copied from flash, .bss zeroed, the FPU switched on (hard-float code runs from the first
 * instruction of main), then main. No heap: nothing here or in the link provides _sbrk, so any
 * malloc fails the link. */
#include <stdint.h>

#include "stm32f4.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));
void USART2_IRQHandler(void) __attribute__((weak, alias("Default_Handler")));

/* A fault or an unexpected interrupt: stop here (a debugger shows where; the bench sees a
 * firmware that no longer answers). */
void Default_Handler(void)
{
    for (;;)
        wait_for_interrupt();
}

/* System exceptions, then the STM32F405's 82 interrupts; every unused one is Default_Handler. */
#define D Default_Handler
#define D8 D, D, D, D, D, D, D, D
__attribute__((section(".isr_vector"), used)) void (*const vectors[16 + 82])(void) = {
    (void (*)(void))(uintptr_t)&_estack, Reset_Handler, D, D, D, D, D, D, D, D, D, D, D, D, D,
    SysTick_Handler,
    D8, D8, D8, D8, D, D, D, D, D, D, /* IRQ 0..37 */
    USART2_IRQHandler,                /* IRQ 38 (bra_board.h: BRA_UART_IRQ) */
    D, D8, D8, D8, D8, D8,            /* IRQ 39..79 */
    D, D,                             /* IRQ 80, 81 */
};
#undef D8
#undef D

/* Plain loops, not memcpy/memset: no library call runs before .data is in place. */
__attribute__((optimize("no-tree-loop-distribute-patterns"))) void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    SCB_CPACR |= 0xFu << 20; /* CP10 + CP11 full access: the FPU */
    barrier();
    while (dst < &_edata)
        *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;)
        *dst++ = 0;
    main();
    for (;;)
        wait_for_interrupt();
}
