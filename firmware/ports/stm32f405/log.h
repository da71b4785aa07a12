/**
 * @file log.h
 * Log output on USART1 of the STM32F405 port (log.c). Uses the pins (gpio.h)
 * only, not the rest of the port.
 */
#ifndef BOARD_LOG_H
#define BOARD_LOG_H

#include <stdint.h>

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

#endif /* BOARD_LOG_H */
