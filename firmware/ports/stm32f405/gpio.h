/**
 * @file gpio.h
 * GPIO pin set-up of the STM32F405 port, shared by the CAN, log and LED code.
 * Depends on nothing else of the port (stm32f405_regs.h only, in gpio.c).
 */
#ifndef BOARD_GPIO_H
#define BOARD_GPIO_H

#include <stdint.h>

/** GPIO mode values (MODER). */
#define BOARD_GPIO_INPUT 0u
#define BOARD_GPIO_OUTPUT 1u
#define BOARD_GPIO_AF 2u

/** Configure pin `pin` of port `port` (0 = A ...): mode, alternate function, pull-up. */
void board_gpio_config(uint32_t port, uint32_t pin, uint32_t mode, uint32_t af, int pull_up);

#endif /* BOARD_GPIO_H */
