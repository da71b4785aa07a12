/*
 * Log output on USART1 (PA9 TX / PA10 RX, AF7): the main loop writes into a
 * ring, the USART1 interrupt drains it while TXE is set and re-arms TXEIE
 * while bytes remain. The main loop starts the drain by setting the
 * interrupt pending in the NVIC, so only the interrupt ever touches CR1 and
 * DR (no read-modify-write race) and nothing ever waits for the UART.
 * QEMU's USART model keeps TXE set and has no TXE interrupt: the pended
 * interrupt drains the whole ring at once there.
 */
#include <stdint.h>

#include "board_config.h"
#include "gpio.h"
#include "log.h"
#include "spsc.h"
#include "stm32f405_regs.h"

_Static_assert((NSM_STM32_LOG_RING & (NSM_STM32_LOG_RING - 1u)) == 0u, "log ring: power of two");

#define UART_PORT 0u /* A */
#define UART_TX_PIN 9u
#define UART_RX_PIN 10u
#define UART_AF 7u

static char s_buf[NSM_STM32_LOG_RING];
static board_spsc s_ring;
static uint32_t s_dropped;
static int s_ready;

#if NSM_STM32_SEMIHOSTING
/* ARM semihosting SYS_WRITE0 (0x04): r0 = op, r1 = NUL-terminated string. */
static void semihost_write0(const char *s)
{
    register uint32_t r0 __asm__("r0") = 0x04u;
    register const char *r1 __asm__("r1") = s;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
}
#endif

void board_log_init(uint32_t pclk2_hz)
{
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN_Msk << UART_PORT;
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN_Msk;
    (void)RCC_APB2ENR;
    board_gpio_config(UART_PORT, UART_TX_PIN, BOARD_GPIO_AF, UART_AF, 0);
    board_gpio_config(UART_PORT, UART_RX_PIN, BOARD_GPIO_AF, UART_AF, 1);
    /* Oversampling by 16: BRR = mantissa.fraction(4 bits) = PCLK2 / baud, rounded. */
    USART1_BRR = (pclk2_hz + NSM_STM32_UART_BAUD / 2u) / NSM_STM32_UART_BAUD;
    USART1_CR1 = USART1_CR1_UE_Msk | USART1_CR1_TE_Msk | USART1_CR1_RE_Msk;
    NVIC_IPR_BYTE(USART1_IRQn) = (uint8_t)(NSM_STM32_PRIO_UART << (8u - NVIC_PRIO_BITS));
    NVIC_ISER(USART1_IRQn) = NVIC_BIT(USART1_IRQn);
    s_ready = 1;
}

void USART1_IRQHandler(void)
{
    /* Bounded: at most one ring's worth per entry. */
    for (uint32_t n = 0; n < NSM_STM32_LOG_RING && (USART1_SR & USART1_SR_TXE_Msk) != 0u; n++) {
        if (!board_spsc_can_pop(&s_ring)) {
            break;
        }
        USART1_DR = (uint8_t)s_buf[board_spsc_tail_index(&s_ring, NSM_STM32_LOG_RING)];
        board_spsc_pop_commit(&s_ring);
    }
    if (board_spsc_count(&s_ring) != 0u) {
        USART1_CR1 |= USART1_CR1_TXEIE_Msk;
    } else {
        USART1_CR1 &= ~USART1_CR1_TXEIE_Msk;
    }
}

void board_log_str(const char *s)
{
#if NSM_STM32_SEMIHOSTING
    semihost_write0(s);
#endif
    for (; *s != '\0'; s++) {
        if (!board_spsc_can_push(&s_ring, NSM_STM32_LOG_RING)) {
            s_dropped++;
            continue;
        }
        s_buf[board_spsc_head_index(&s_ring, NSM_STM32_LOG_RING)] = *s;
        board_spsc_push_commit(&s_ring);
    }
    if (s_ready) {
        NVIC_ISPR(USART1_IRQn) = NVIC_BIT(USART1_IRQn);
    }
}

void board_log_u32(uint32_t v)
{
    char tmp[11];
    int i = 10;
    tmp[i] = '\0';
    do {
        tmp[--i] = (char)('0' + (v % 10u));
        v /= 10u;
    } while (v != 0u && i > 0);
    board_log_str(&tmp[i]);
}

void board_log_i32(int32_t v)
{
    if (v < 0) {
        board_log_str("-");
        board_log_u32((uint32_t)(-(v + 1)) + 1u);
    } else {
        board_log_u32((uint32_t)v);
    }
}

void board_log_hex(uint32_t v)
{
    static const char digits[] = "0123456789abcdef";
    char tmp[11];
    tmp[0] = '0';
    tmp[1] = 'x';
    for (int i = 0; i < 8; i++) {
        tmp[2 + i] = digits[(v >> (28 - 4 * i)) & 0xFu];
    }
    tmp[10] = '\0';
    board_log_str(tmp);
}

uint32_t board_log_dropped(void) { return s_dropped; }

void board_log_flush_polled(uint32_t max_chars)
{
    /* With interrupts masked this caller is the only consumer. Each
     * character waits a bounded number of polls (a dead UART cannot hang us). */
    uint32_t primask = nsm_irq_save();
    for (uint32_t n = 0; n < max_chars && board_spsc_can_pop(&s_ring); n++) {
        for (uint32_t spin = 0; spin < 200000u && (USART1_SR & USART1_SR_TXE_Msk) == 0u; spin++) {
        }
        USART1_DR = (uint8_t)s_buf[board_spsc_tail_index(&s_ring, NSM_STM32_LOG_RING)];
        board_spsc_pop_commit(&s_ring);
    }
    nsm_irq_restore(primask);
}
