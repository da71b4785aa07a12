/*
 * Clock tree (168 MHz from the 8 MHz HSE, HSI fallback) and the time base
 * (SysTick extended to a 64-bit cycle counter; QEMU models SysTick but not
 * the DWT cycle counter, so one mechanism serves both).
 */
#include <stdint.h>

#include "board_config.h"
#include "clock.h"
#include "nsm_hal.h"
#include "stm32f405_regs.h"

/* ---- nominal tree, checked at compile time (RM0090 6.3.2, datasheet table 17) */
#define CLK_VCO_IN_HZ (NSM_STM32_HSE_HZ / NSM_STM32_PLL_M)
#define CLK_VCO_OUT_HZ (CLK_VCO_IN_HZ * NSM_STM32_PLL_N)
#define CLK_SYSCLK_HZ (CLK_VCO_OUT_HZ / NSM_STM32_PLL_P)
#define CLK_HCLK_HZ (CLK_SYSCLK_HZ / NSM_STM32_AHB_DIV)
#define CLK_PCLK1_HZ (CLK_HCLK_HZ / NSM_STM32_APB1_DIV)
#define CLK_PCLK2_HZ (CLK_HCLK_HZ / NSM_STM32_APB2_DIV)

_Static_assert(NSM_STM32_PLL_M >= 2u && NSM_STM32_PLL_M <= 63u, "PLLM 2..63");
_Static_assert(NSM_STM32_PLL_N >= 50u && NSM_STM32_PLL_N <= 432u, "PLLN 50..432");
_Static_assert(NSM_STM32_PLL_P == 2u || NSM_STM32_PLL_P == 4u || NSM_STM32_PLL_P == 6u || NSM_STM32_PLL_P == 8u,
               "PLLP 2, 4, 6 or 8");
_Static_assert(NSM_STM32_PLL_Q >= 2u && NSM_STM32_PLL_Q <= 15u, "PLLQ 2..15");
_Static_assert(CLK_VCO_IN_HZ >= 950000u && CLK_VCO_IN_HZ <= 2100000u, "VCO input 0.95..2.1 MHz");
_Static_assert(NSM_STM32_HSI_HZ / NSM_STM32_PLL_M_HSI == CLK_VCO_IN_HZ, "HSI fallback keeps the VCO input");
_Static_assert(CLK_VCO_OUT_HZ >= 100000000u && CLK_VCO_OUT_HZ <= 432000000u, "VCO output 100..432 MHz");
_Static_assert(CLK_SYSCLK_HZ <= 168000000u, "SYSCLK <= 168 MHz");
_Static_assert(CLK_PCLK1_HZ <= 42000000u, "APB1 <= 42 MHz");
_Static_assert(CLK_PCLK2_HZ <= 84000000u, "APB2 <= 84 MHz");
_Static_assert(CLK_HCLK_HZ % 1000000u == 0u, "HCLK a whole number of MHz (time base)");
_Static_assert(NSM_STM32_FLASH_LATENCY <= 7u, "flash latency field");
_Static_assert(NSM_STM32_FLASH_LATENCY >= (CLK_HCLK_HZ - 1u) / 30000000u, "flash wait states for HCLK at 2.7-3.6 V");

static uint32_t hpre_bits(uint32_t div)
{
    switch (div) {
    case 2u: return 0x8u;
    case 4u: return 0x9u;
    case 8u: return 0xAu;
    case 16u: return 0xBu;
    case 64u: return 0xCu;
    case 128u: return 0xDu;
    case 256u: return 0xEu;
    case 512u: return 0xFu;
    default: return 0x0u;
    }
}

static uint32_t hpre_div(uint32_t bits)
{
    static const uint16_t div[8] = {2u, 4u, 8u, 16u, 64u, 128u, 256u, 512u};
    return (bits & 0x8u) ? div[bits & 0x7u] : 1u;
}

static uint32_t ppre_bits(uint32_t div)
{
    switch (div) {
    case 2u: return 0x4u;
    case 4u: return 0x5u;
    case 8u: return 0x6u;
    case 16u: return 0x7u;
    default: return 0x0u;
    }
}

static uint32_t ppre_div(uint32_t bits) { return (bits & 0x4u) ? (2u << (bits & 0x3u)) : 1u; }

/** Spin until (reg & mask) == want, at most `loops` times; 1 when reached. */
static int wait_bits(const volatile uint32_t *reg, uint32_t mask, uint32_t want, uint32_t loops)
{
    for (uint32_t i = 0; i < loops; i++) {
        if ((*reg & mask) == want) {
            return 1;
        }
    }
    return (*reg & mask) == want;
}

static void fill_from_registers(board_clocks *c)
{
    uint32_t cfgr = RCC_CFGR;
    uint32_t sws = (cfgr & RCC_CFGR_SWS_Msk) >> RCC_CFGR_SWS_Pos;
    uint32_t sys = NSM_STM32_HSI_HZ;
    if (sws == 1u) {
        sys = NSM_STM32_HSE_HZ;
    } else if (sws == 2u) {
        uint32_t pll = RCC_PLLCFGR;
        uint32_t m = (pll & RCC_PLLCFGR_PLLM_Msk) >> RCC_PLLCFGR_PLLM_Pos;
        uint32_t n = (pll & RCC_PLLCFGR_PLLN_Msk) >> RCC_PLLCFGR_PLLN_Pos;
        uint32_t p = 2u * (((pll & RCC_PLLCFGR_PLLP_Msk) >> RCC_PLLCFGR_PLLP_Pos) + 1u);
        uint32_t src = (pll & RCC_PLLCFGR_PLLSRC_Msk) ? NSM_STM32_HSE_HZ : NSM_STM32_HSI_HZ;
        sys = m != 0u ? (uint32_t)(((uint64_t)src / m) * n / p) : 0u;
    }
    uint32_t apb1 = ppre_div((cfgr & RCC_CFGR_PPRE1_Msk) >> RCC_CFGR_PPRE1_Pos);
    c->sysclk_hz = sys;
    c->hclk_hz = sys / hpre_div((cfgr & RCC_CFGR_HPRE_Msk) >> RCC_CFGR_HPRE_Pos);
    c->pclk1_hz = c->hclk_hz / apb1;
    c->pclk2_hz = c->hclk_hz / ppre_div((cfgr & RCC_CFGR_PPRE2_Msk) >> RCC_CFGR_PPRE2_Pos);
    /* RM0090 6.2: timers on APB1 run at PCLK1 if APB1 is undivided, else 2 x PCLK1. */
    c->tim_apb1_hz = apb1 == 1u ? c->pclk1_hz : 2u * c->pclk1_hz;
    c->flash_latency = (FLASH_ACR & FLASH_ACR_LATENCY_Msk) >> FLASH_ACR_LATENCY_Pos;
}

void board_clock_init(board_clocks *c)
{
    c->reset_flags = RCC_CSR & (RCC_CSR_BORRSTF_Msk | RCC_CSR_PADRSTF_Msk | RCC_CSR_PORRSTF_Msk |
                                RCC_CSR_SFTRSTF_Msk | RCC_CSR_WDGRSTF_Msk | RCC_CSR_WWDGRSTF_Msk |
                                RCC_CSR_LPWRRSTF_Msk);
    RCC_CSR |= RCC_CSR_RMVF_Msk;
    c->tim_measured_hz = 0u;

    /* On silicon the oscillator the core runs from is always ON and READY, so
     * RCC_CR can never read 0. An emulator without an RCC model (QEMU's
     * netduinoplus2) reads 0: assume the nominal tree and go on. */
    if (RCC_CR == 0u) {
        c->source = BOARD_CLK_EMULATED;
        c->sysclk_hz = NSM_STM32_EMU_SYSCLK_HZ;
        c->hclk_hz = c->sysclk_hz / NSM_STM32_AHB_DIV;
        c->pclk1_hz = c->hclk_hz / NSM_STM32_APB1_DIV;
        c->pclk2_hz = c->hclk_hz / NSM_STM32_APB2_DIV;
        c->tim_apb1_hz = NSM_STM32_APB1_DIV == 1u ? c->pclk1_hz : 2u * c->pclk1_hz;
        c->flash_latency = 0u;
        return;
    }

    /* Regulator scale 1 (needed above 144 MHz). */
    RCC_APB1ENR |= RCC_APB1ENR_PWREN_Msk;
    (void)RCC_APB1ENR;
    PWR_CR |= PWR_CR_VOS_Msk;

    /* Start from a known state whatever ran before (a bootloader may have left
     * the PLL on): HSI on, SYSCLK = HSI, PLL off. */
    RCC_CR |= RCC_CR_HSION_Msk;
    (void)wait_bits(&RCC_CR, RCC_CR_HSIRDY_Msk, RCC_CR_HSIRDY_Msk, NSM_STM32_PLL_TIMEOUT_LOOPS);
    RCC_CFGR &= ~RCC_CFGR_SW_Msk; /* SW = 0: HSI */
    (void)wait_bits(&RCC_CFGR, RCC_CFGR_SWS_Msk, 0u, NSM_STM32_PLL_TIMEOUT_LOOPS);
    RCC_CR &= ~(RCC_CR_PLLON_Msk | RCC_CR_CSSON_Msk);
    (void)wait_bits(&RCC_CR, RCC_CR_PLLRDY_Msk, 0u, NSM_STM32_PLL_TIMEOUT_LOOPS);

    /* HSE, bounded: a missing or dead crystal must not stop the board. */
    uint32_t hse_on = RCC_CR_HSEON_Msk;
#if NSM_STM32_HSE_BYPASS
    hse_on |= RCC_CR_HSEBYP_Msk;
#endif
    RCC_CR |= hse_on;
    int hse = wait_bits(&RCC_CR, RCC_CR_HSERDY_Msk, RCC_CR_HSERDY_Msk, NSM_STM32_HSE_TIMEOUT_LOOPS);
    if (!hse) {
        RCC_CR &= ~(RCC_CR_HSEON_Msk | RCC_CR_HSEBYP_Msk);
    }
    uint32_t m = hse ? NSM_STM32_PLL_M : NSM_STM32_PLL_M_HSI;
    uint32_t pllcfgr = (m << RCC_PLLCFGR_PLLM_Pos) | (NSM_STM32_PLL_N << RCC_PLLCFGR_PLLN_Pos);
    pllcfgr |= ((NSM_STM32_PLL_P / 2u) - 1u) << RCC_PLLCFGR_PLLP_Pos; /* 0 for P = 2 */
    pllcfgr |= NSM_STM32_PLL_Q << RCC_PLLCFGR_PLLQ_Pos;
    if (hse) {
        pllcfgr |= RCC_PLLCFGR_PLLSRC_Msk;
    }
    RCC_PLLCFGR = pllcfgr;
    RCC_CR |= RCC_CR_PLLON_Msk;
    int pll = wait_bits(&RCC_CR, RCC_CR_PLLRDY_Msk, RCC_CR_PLLRDY_Msk, NSM_STM32_PLL_TIMEOUT_LOOPS);

    if (pll) {
        /* Wait states and caches first, then the dividers, then the switch. */
        FLASH_ACR = (NSM_STM32_FLASH_LATENCY << FLASH_ACR_LATENCY_Pos) | FLASH_ACR_PRFTEN_Msk |
                    FLASH_ACR_ICEN_Msk | FLASH_ACR_DCEN_Msk;
        int ws = wait_bits(&FLASH_ACR, FLASH_ACR_LATENCY_Msk, NSM_STM32_FLASH_LATENCY << FLASH_ACR_LATENCY_Pos,
                           NSM_STM32_PLL_TIMEOUT_LOOPS);
        if (ws) {
            RCC_CFGR = (RCC_CFGR & ~(RCC_CFGR_HPRE_Msk | RCC_CFGR_PPRE1_Msk | RCC_CFGR_PPRE2_Msk)) |
                       (hpre_bits(NSM_STM32_AHB_DIV) << RCC_CFGR_HPRE_Pos) |
                       (ppre_bits(NSM_STM32_APB1_DIV) << RCC_CFGR_PPRE1_Pos) |
                       (ppre_bits(NSM_STM32_APB2_DIV) << RCC_CFGR_PPRE2_Pos);
            RCC_CFGR = (RCC_CFGR & ~RCC_CFGR_SW_Msk) | (2u << RCC_CFGR_SW_Pos);
            pll = wait_bits(&RCC_CFGR, RCC_CFGR_SWS_Msk, 2u << RCC_CFGR_SWS_Pos, NSM_STM32_PLL_TIMEOUT_LOOPS);
        } else {
            pll = 0;
        }
    }
    if (!pll) {
        /* Stay on HSI at 16 MHz with undivided buses: slow, but every rate
         * derived below (tick, CAN, UART) is still right. */
        RCC_CFGR = RCC_CFGR & ~(RCC_CFGR_SW_Msk | RCC_CFGR_HPRE_Msk | RCC_CFGR_PPRE1_Msk | RCC_CFGR_PPRE2_Msk);
        RCC_CR &= ~RCC_CR_PLLON_Msk;
        c->source = BOARD_CLK_HSI;
    } else {
        c->source = hse ? BOARD_CLK_PLL_HSE : BOARD_CLK_PLL_HSI;
        if (hse) {
            /* HSE failure later raises an NMI (NMI_Handler stops the board). */
            RCC_CR |= RCC_CR_CSSON_Msk;
        }
    }
    fill_from_registers(c);
}

/* ---------------------------------------------------------------- time base */

#define SYSTICK_MAX_RELOAD 0x00FFFFFFu

static volatile uint32_t s_systick_wraps;
static uint32_t s_systick_reload = SYSTICK_MAX_RELOAD;
static uint64_t s_cycles_base;    /* cycles counted before the last SysTick reprogramming */
static uint32_t s_pend_irq_bit;   /* != 0: SysTick drives the tick by pending this IRQ */
static uint32_t s_pend_irqn;
static uint32_t s_hclk_hz = NSM_STM32_HSI_HZ;

uint32_t board_hclk_hz(void) { return s_hclk_hz; }

void SysTick_Handler(void)
{
    s_systick_wraps = s_systick_wraps + 1u;
    if (s_pend_irq_bit != 0u) {
        NVIC_ISPR(s_pend_irqn) = s_pend_irq_bit;
    }
}

static void systick_program(uint32_t reload)
{
    SYSTICK_CSR = 0u;
    s_systick_reload = reload;
    s_systick_wraps = 0u;
    SYSTICK_RVR = reload;
    SYSTICK_CVR = 0u;
    SYSTICK_CSR = SYSTICK_CSR_CLKSOURCE_Msk | SYSTICK_CSR_TICKINT_Msk | SYSTICK_CSR_ENABLE_Msk;
}

void board_time_init(uint32_t hclk_hz)
{
    s_hclk_hz = hclk_hz != 0u ? hclk_hz : NSM_STM32_HSI_HZ;
    s_cycles_base = 0u;
    s_pend_irq_bit = 0u;
    SCB_SHPR3 = (SCB_SHPR3 & ~SCB_SHPR3_PRI_15_Msk) |
                ((NSM_STM32_PRIO_SYSTICK << (8u - NVIC_PRIO_BITS)) << SCB_SHPR3_PRI_15_Pos);
    systick_program(SYSTICK_MAX_RELOAD);
}

void board_time_drive_tick(uint32_t tick_hz, uint32_t irqn)
{
    uint32_t primask = nsm_irq_save();
    uint64_t now = board_cycles();
    s_cycles_base = now;
    s_pend_irqn = irqn;
    s_pend_irq_bit = NVIC_BIT(irqn);
    systick_program(s_hclk_hz / tick_hz - 1u);
    nsm_irq_restore(primask);
}

uint64_t board_cycles(void)
{
    uint32_t primask = nsm_irq_save();
    uint32_t wraps = s_systick_wraps;
    uint32_t v = SYSTICK_CVR;
    if (SCB_ICSR & SCB_ICSR_PENDSTSET_Msk) {
        /* Wrapped, but the handler has not run (we masked it): count it here
         * and re-read, the first value may be from before the wrap. */
        v = SYSTICK_CVR;
        wraps++;
    }
    uint32_t reload = s_systick_reload;
    uint64_t base = s_cycles_base;
    nsm_irq_restore(primask);
    if (v > reload) {
        v = reload;
    }
    return base + (uint64_t)wraps * ((uint64_t)reload + 1u) + (uint64_t)(reload - v);
}

uint64_t nsm_hal_time_us(void)
{
    uint64_t cyc = board_cycles();
    uint32_t mhz = s_hclk_hz / 1000000u;
    if (mhz * 1000000u == s_hclk_hz) {
        return cyc / mhz;
    }
    return (cyc / s_hclk_hz) * 1000000u + ((cyc % s_hclk_hz) * 1000000u) / s_hclk_hz;
}

void board_delay_us(uint32_t us)
{
    uint64_t end = board_cycles() + (uint64_t)us * (s_hclk_hz / 1000000u);
    while (board_cycles() < end) {
    }
}

uint32_t board_measure_tim2_hz(void)
{
    /* Count TIM2 (prescaled by 16, 16-bit safe) over ~1 ms of core cycles. */
    const uint32_t psc = 16u;
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN_Msk;
    (void)RCC_APB1ENR;
    TIM2_CR1 = TIM2_CR1_URS_Msk;
    TIM2_DIER = 0u;
    TIM2_PSC = psc - 1u;
    TIM2_ARR = 0xFFFFu;
    TIM2_EGR = TIM2_EGR_UG_Msk; /* load the prescaler */
    TIM2_CNT = 0u;
    TIM2_SR = 0u;
    TIM2_CR1 = TIM2_CR1_URS_Msk | TIM2_CR1_CEN_Msk;
    uint64_t c0 = board_cycles();
    uint32_t t0 = TIM2_CNT;
    uint64_t span = s_hclk_hz / 1000u;
    uint64_t c1;
    do {
        c1 = board_cycles();
    } while (c1 - c0 < span);
    uint32_t t1 = TIM2_CNT;
    TIM2_CR1 = 0u;
    uint32_t counts = (t1 - t0) & 0xFFFFu;
    // cppcheck-suppress knownConditionTrueFalse ; two reads of a running (volatile) counter
    if (counts == 0u || c1 == c0) {
        return 0u;
    }
    return (uint32_t)(((uint64_t)counts * psc * s_hclk_hz) / (c1 - c0));
}
