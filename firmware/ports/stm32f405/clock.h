/**
 * @file clock.h
 * Clock tree and time base of the STM32F405 port (clock.c): PLL from HSE with
 * HSI fallbacks, SysTick as a 64-bit cycle counter. Depends on nothing else of the port.
 */
#ifndef BOARD_CLOCK_H
#define BOARD_CLOCK_H

#include <stdint.h>

/** Where SYSCLK comes from after board_clock_init. */
typedef enum {
    BOARD_CLK_PLL_HSE = 0, /**< nominal: PLL from the 8 MHz crystal */
    BOARD_CLK_PLL_HSI = 1, /**< HSE did not start: PLL from the 16 MHz RC */
    BOARD_CLK_HSI = 2,     /**< PLL did not lock either: 16 MHz RC directly */
    BOARD_CLK_EMULATED = 3 /**< the RCC does not answer (emulator): nominal clocks assumed */
} board_clk_source;

/** The clock tree as configured (Hz). */
typedef struct {
    board_clk_source source;
    uint32_t sysclk_hz;
    uint32_t hclk_hz;
    uint32_t pclk1_hz;
    uint32_t pclk2_hz;
    uint32_t tim_apb1_hz;     /**< clock of TIM2..7 (2 x PCLK1 when APB1 is divided) */
    uint32_t tim_measured_hz; /**< TIM2 clock measured against SysTick at boot (0: failed) */
    uint32_t flash_latency;   /**< wait states read back */
    uint32_t reset_flags;     /**< RCC_CSR reset flags at boot (cleared afterwards) */
} board_clocks;

/** Configure the clock tree (bounded waits; falls back to HSI) and fill *c. */
void board_clock_init(board_clocks *c);

/* ---------------------------------------------------------- time base */

/** Start SysTick as a free-running 24-bit counter at HCLK, extended to 64 bits. */
void board_time_init(uint32_t hclk_hz);
/** HCLK the time base counts, Hz. */
uint32_t board_hclk_hz(void);
/** Fallback tick: SysTick wraps at tick_hz and sets interrupt irqn pending on each wrap
 *  (used when TIM2 does not keep its period, as in QEMU 7.2). The time base continues. */
void board_time_drive_tick(uint32_t tick_hz, uint32_t irqn);
/** Core cycles since board_time_init (64-bit, any context). */
uint64_t board_cycles(void);
/** Busy-wait (boot only). */
void board_delay_us(uint32_t us);
/** Measure TIM2's input clock against SysTick over about 1 ms; 0 if TIM2 does not count. */
uint32_t board_measure_tim2_hz(void);

#endif /* BOARD_CLOCK_H */
