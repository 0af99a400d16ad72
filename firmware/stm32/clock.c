/* Clocks and the tick (hal.h). */
#include "bra_board.h"
#include "hal.h"
#include "stm32f4.h"

#define HSI_HZ 16000000u
#define SPIN 1000000u /* bounded waits: a part that never says ready stays on the HSI */

typedef struct {
    uint32_t dev_id, core_hz, plln, pllp_bits, pllq, latency, ppre1_bits, apb1_div, vos_bits;
} pll_setting_t;

/* PLLM = 16 (1 MHz from the HSI); SYSCLK = PLLN / PLLP MHz; APB1 <= 42/50 MHz. */
static const pll_setting_t settings[] = {
    {0x413u, 168000000u, 336u, 0u, 7u, 5u, 5u, 4u, 0u},    /* F405/407: /2, APB1 /4, 5 WS */
    {0x423u, 84000000u, 336u, 1u, 7u, 2u, 4u, 2u, 0u},     /* F401xB/C: /4, APB1 /2, 2 WS */
    {0x433u, 84000000u, 336u, 1u, 7u, 2u, 4u, 2u, 0u},     /* F401xD/E */
    {0x431u, 100000000u, 400u, 1u, 8u, 3u, 4u, 2u, 3u},    /* F411: /4, scale 1, 3 WS */
};

static clock_info_t info;

static int wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    uint32_t n;
    for (n = 0; n < SPIN; n++)
        if ((*reg & mask) == want)
            return 0;
    return -1;
}

const clock_info_t *clock_init(void)
{
    size_t i;
    const pll_setting_t *s = NULL;
    info.dev_id = DBGMCU_IDCODE & 0xFFFu;
    info.core_hz = info.apb1_hz = HSI_HZ;
    if (RCC_CR == 0u) { /* HSION reads 1 on every real part; QEMU's RCC is not modelled */
        info.emulated = 1;
        info.core_hz = info.apb1_hz = 168000000u; /* netduinoplus2's SYSCLK */
        return &info;
    }
    for (i = 0; i < sizeof settings / sizeof settings[0]; i++)
        if (settings[i].dev_id == info.dev_id)
            s = &settings[i];
    if (!s)
        return &info;
    RCC_APB1ENR |= 1u << 28; /* PWR */
    if (s->vos_bits)
        PWR_CR = (PWR_CR & ~(3u << 14)) | s->vos_bits << 14;
    RCC_PLLCFGR = 16u | s->plln << 6 | s->pllp_bits << 16 | s->pllq << 24; /* source: HSI */
    RCC_CR |= 1u << 24;                                                   /* PLLON */
    if (wait_set(&RCC_CR, 1u << 25, 1u << 25) != 0)
        return &info;
    FLASH_ACR = s->latency | 7u << 8; /* prefetch, instruction and data caches */
    RCC_CFGR = (RCC_CFGR & ~0xFCF3u) | s->ppre1_bits << 10 | 2u; /* AHB /1, APB2 /1 or /2, PLL */
    if (s->core_hz > 84000000u)
        RCC_CFGR |= 4u << 13; /* APB2 /2: at most 84 MHz */
    if (wait_set(&RCC_CFGR, 0xCu, 0x8u) != 0)
        return &info;
    info.core_hz = s->core_hz;
    info.apb1_hz = s->core_hz / s->apb1_div;
    return &info;
}

static volatile uint32_t ticks;
static uint32_t reload;

void SysTick_Handler(void) { ticks++; }

void tick_init(uint32_t core_hz)
{
    reload = core_hz / BRA_TICK_HZ - 1u;
    SYST_RVR = reload;
    SYST_CVR = 0;
    SYST_CSR = 7u; /* processor clock, interrupt, enable */
}

uint64_t clock_us(void)
{
    uint32_t t0, t1, left;
    do { /* a tick between the two reads of `ticks`: read again */
        t0 = ticks;
        left = SYST_CVR;
        t1 = ticks;
    } while (t0 != t1);
    return (uint64_t)t0 * (1000000u / BRA_TICK_HZ) +
           (uint64_t)(reload - left) * (1000000u / BRA_TICK_HZ) / (reload + 1u);
}
