/*
 * GPIO pin set-up of the STM32F405 port (gpio.h).
 */
#include <stdint.h>

#include "gpio.h"
#include "stm32f405_regs.h"

void board_gpio_config(uint32_t port, uint32_t pin, uint32_t mode, uint32_t af, int pull_up)
{
    uint32_t base = GPIOA_BASE + port * GPIO_PORT_STRIDE;
    uint32_t two = 0x3u << GPIO_MODER_MODER_Pos(pin);
    GPIO_REG(base, MODER) = (GPIO_REG(base, MODER) & ~two) | (mode << GPIO_MODER_MODER_Pos(pin));
    GPIO_REG(base, OTYPER) &= ~(1u << GPIO_OTYPER_OT_Pos(pin)); /* push-pull */
    /* Medium speed (25 MHz): enough for 1 Mbit/s edges, less EMI than high. */
    GPIO_REG(base, OSPEEDR) = (GPIO_REG(base, OSPEEDR) & ~two) | (0x1u << GPIO_OSPEEDR_OSPEEDR_Pos(pin));
    GPIO_REG(base, PUPDR) = (GPIO_REG(base, PUPDR) & ~two) | ((pull_up ? 0x1u : 0x0u) << GPIO_PUPDR_PUPDR_Pos(pin));
    if (pin < 8u) {
        uint32_t sh = GPIO_AFRL_AFRL_Pos(pin);
        GPIO_REG(base, AFRL) = (GPIO_REG(base, AFRL) & ~(0xFu << sh)) | ((af & 0xFu) << sh);
    } else {
        uint32_t sh = GPIO_AFRH_AFRH_Pos(pin);
        GPIO_REG(base, AFRH) = (GPIO_REG(base, AFRH) & ~(0xFu << sh)) | ((af & 0xFu) << sh);
    }
}
