/**
 * @file board.h
 * Internal interfaces of the STM32F405 port (clock, time base, CAN, log,
 * watchdog). The portable core never sees this header: it only calls
 * nsm_hal.h, which this port implements.
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdint.h>

#include "nsm_hal.h"

/* ------------------------------------------------------------------ clock */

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
    uint32_t tim_apb1_hz;    /**< clock of TIM2..7 (2 x PCLK1 when APB1 is divided) */
    uint32_t tim_measured_hz;/**< TIM2 clock measured against SysTick at boot (0: failed) */
    uint32_t flash_latency;  /**< wait states read back */
    uint32_t reset_flags;    /**< RCC_CSR reset flags at boot (cleared afterwards) */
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

/* ------------------------------------------------------------------ CAN */

/** Result of board_can_init. */
typedef enum {
    BOARD_CAN_OK = 0,
    BOARD_CAN_INIT_TIMEOUT = 1, /**< INAK never set: controller not answering */
    BOARD_CAN_SYNC_TIMEOUT = 2, /**< left init mode but never saw 11 recessive bits (bus stuck) */
    BOARD_CAN_BAD_TIMING = 3    /**< no valid bit timing for this PCLK1 */
} board_can_status;

/** Counters of the CAN driver (read by the status line). */
typedef struct {
    volatile uint32_t rx_frames;     /**< frames pushed into the ring */
    volatile uint32_t rx_ring_drops; /**< frames lost because the ring was full */
    volatile uint32_t rx_fifo_overruns; /**< FOVR0 events (hardware FIFO overrun) */
    uint32_t tx_frames;              /**< frames queued into a mailbox */
    uint32_t tx_full;                /**< sends refused: no empty mailbox / controller down */
    uint32_t tx_aborts;              /**< mailboxes still pending at the next tick, aborted */
    uint32_t torque_frames;          /**< Set_Input_Torque frames queued (both drives) */
    uint32_t torque_nonzero;         /**< ... of which with a non-zero torque */
    uint32_t btr;                    /**< bit timing register value used */
} board_can_stats;

/** Initialise bxCAN1 (pins, timing, filters, RX interrupt). Never hangs. */
board_can_status board_can_init(uint32_t pclk1_hz);
/** Start of a control tick: abort mailboxes still pending from the previous tick. */
void board_can_tick_begin(void);
/** Stop transmitting for good (fatal fault path): abort everything, enter init mode. */
void board_can_silence(void);
/** Driver counters. */
const board_can_stats *board_can_get_stats(void);
/** Human-readable name of a board_can_status. */
const char *board_can_status_name(board_can_status s);

/* ------------------------------------------------------------------ log */

/** USART1 at NSM_STM32_UART_BAUD from PCLK2 (PA9 TX, PA10 RX). */
void board_log_init(uint32_t pclk2_hz);
/** Queue a string (thread context only; never blocks; drops and counts on overflow). */
void board_log_str(const char *s);
/** Queue an unsigned decimal. */
void board_log_u32(uint32_t v);
/** Queue a signed decimal. */
void board_log_i32(int32_t v);
/** Queue 0x-prefixed hex (8 digits). */
void board_log_hex(uint32_t v);
/** Characters dropped because the ring was full. */
uint32_t board_log_dropped(void);
/** Push up to max_chars queued characters out with interrupts masked (fatal path); every wait bounded. */
void board_log_flush_polled(uint32_t max_chars);

/* ------------------------------------------------------------ watchdog */

/** Start the IWDG (cannot be stopped afterwards). */
void board_watchdog_start(void);
/** Number of nsm_hal_watchdog_refresh calls. */
uint32_t board_watchdog_refreshes(void);

/* ------------------------------------------------------------ fault LED */

/** Configure the LED pin (off). */
void board_led_init(void);

/* ----------------------------------------------------------- fatal path */

/** Unrecoverable: stop CAN, LED on, report, wait for the IWDG reset. Never returns. */
void board_fatal(const char *why, uint32_t detail) __attribute__((noreturn));

/* ------------------------------------------------------- GPIO helpers */

/** GPIO mode values (MODER). */
#define BOARD_GPIO_INPUT 0u
#define BOARD_GPIO_OUTPUT 1u
#define BOARD_GPIO_AF 2u
/** Configure pin `pin` of port `port` (0 = A ...): mode, alternate function, pull-up. */
void board_gpio_config(uint32_t port, uint32_t pin, uint32_t mode, uint32_t af, int pull_up);

#endif /* BOARD_H */
