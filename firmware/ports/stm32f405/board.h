/**
 * @file board.h
 * The board as a whole: watchdog, fault LED and the fatal path (hal.c), the
 * stack figures (startup.c). The portable core never sees this header: it only
 * calls nsm_hal.h, which this port implements. The drivers have headers of their own
 * and include none of the others' but gpio.h and clock.h:
 *   gpio.h   pin set-up (gpio.c), used by can.c, log.c, hal.c
 *   clock.h  clock tree, time base (clock.c)
 *   can.h    bxCAN1 (can.c)
 *   log.h    USART1 log (log.c)
 * and hal.c (this header) sits above can.c and log.c: the fatal path silences CAN and
 * flushes the log.
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdint.h>

/** Start the IWDG (cannot be stopped afterwards). */
void board_watchdog_start(void);
/** Number of nsm_hal_watchdog_refresh calls. */
uint32_t board_watchdog_refreshes(void);
/** on = 1: IWDG timeout ~8 s (/64, reload 4095; >= 5.6 s at the fastest LSI) across a flash erase; 0: back to
 *  the configured timeout (board_config.h). Both reload the counter. */
void board_watchdog_long(int on);

/* ------------------------------------------------------ config store */

/** 1 once after a store erase or program stalled the CPU (flash_store.c): the housekeeping that ran it does not
 *  count the periods it missed as overruns (a SAVE runs only with the drives IDLE). Clears the flag. */
int board_store_stalled_take(void);
/** The same flag, left set (the tick interrupt that preempts a stalled housekeeping). */
int board_store_stalled_peek(void);

/* ------------------------------------------------------------ fault LED */

/** Configure the LED pin (off). */
void board_led_init(void);

/* ----------------------------------------------------------- fatal path */

/** Unrecoverable: stop CAN, LED on, report, wait for the IWDG reset. Never returns. */
void board_fatal(const char *why, uint32_t detail) __attribute__((noreturn));

/* ----------------------------------------------------------- stack */

/** Deepest use of the main stack so far (painted at reset), bytes. */
uint32_t board_stack_high_water(void);
/** Size of the main stack reserved by the linker script, bytes. */
uint32_t board_stack_size(void);

#endif /* BOARD_H */
