/**
 * @file board_config.h
 * Build-time configuration of the STM32F405 controller board. Every value
 * is a macro that a build may override (`make ... STM32_DEFS=-DNAME=value`);
 * docs/ports.md explains the choices. Derived values are checked with
 * _Static_assert in the .c files that use them.
 */
#ifndef BOARD_CONFIG_H
#define BOARD_CONFIG_H

/* ------------------------------------------------------------ clock tree */
/** External crystal (or clock with NSM_STM32_HSE_BYPASS=1), Hz. */
#ifndef NSM_STM32_HSE_HZ
#define NSM_STM32_HSE_HZ 8000000u
#endif
/** 1: HSE is an external clock signal on OSC_IN (bypass), 0: a crystal. */
#ifndef NSM_STM32_HSE_BYPASS
#define NSM_STM32_HSE_BYPASS 0
#endif
/** Internal RC oscillator, Hz (fixed by the silicon). */
#define NSM_STM32_HSI_HZ 16000000u
/** PLL: VCO in = src / M (1..2 MHz), VCO out = in * N (100..432 MHz),
 *  SYSCLK = VCO / P (<= 168 MHz), USB/SDIO = VCO / Q (48 MHz). */
#ifndef NSM_STM32_PLL_M
#define NSM_STM32_PLL_M 8u
#endif
#ifndef NSM_STM32_PLL_N
#define NSM_STM32_PLL_N 336u
#endif
#ifndef NSM_STM32_PLL_P
#define NSM_STM32_PLL_P 2u
#endif
#ifndef NSM_STM32_PLL_Q
#define NSM_STM32_PLL_Q 7u
#endif
/** PLL M when the PLL has to run from HSI (HSE did not start): 16 MHz / 16 = 1 MHz. */
#ifndef NSM_STM32_PLL_M_HSI
#define NSM_STM32_PLL_M_HSI 16u
#endif
/** Bus dividers: HCLK = SYSCLK / AHB (1), PCLK1 = HCLK / APB1 (4), PCLK2 = HCLK / APB2 (2). */
#ifndef NSM_STM32_AHB_DIV
#define NSM_STM32_AHB_DIV 1u
#endif
#ifndef NSM_STM32_APB1_DIV
#define NSM_STM32_APB1_DIV 4u
#endif
#ifndef NSM_STM32_APB2_DIV
#define NSM_STM32_APB2_DIV 2u
#endif
/** Flash wait states (RM0090 table 10: 5 WS for 150..168 MHz at 2.7..3.6 V). */
#ifndef NSM_STM32_FLASH_LATENCY
#define NSM_STM32_FLASH_LATENCY 5u
#endif
/** Bounded waits (loop iterations of about 10 cycles at 16 MHz HSI: ~6 ms each). */
#ifndef NSM_STM32_HSE_TIMEOUT_LOOPS
#define NSM_STM32_HSE_TIMEOUT_LOOPS 10000u
#endif
#ifndef NSM_STM32_PLL_TIMEOUT_LOOPS
#define NSM_STM32_PLL_TIMEOUT_LOOPS 10000u
#endif
/** SYSCLK assumed when the RCC does not answer (an emulator: QEMU's
 *  netduinoplus2 runs its core and SysTick at a fixed 168 MHz). */
#ifndef NSM_STM32_EMU_SYSCLK_HZ
#define NSM_STM32_EMU_SYSCLK_HZ 168000000u
#endif

/* ------------------------------------------------------------ control tick */
/** Control tick rate, Hz (TIM2 update interrupt). */
#ifndef NSM_STM32_TICK_HZ
#define NSM_STM32_TICK_HZ 1000u
#endif
/** TIM2 counter clock, Hz: the counter then reads microseconds within the tick. */
#define NSM_STM32_TIM_COUNT_HZ 1000000u

/* ------------------------------------------------------------------ CAN */
/** Pins of CAN1: 0 = PB8 (RX) / PB9 (TX), 1 = PA11 / PA12, 2 = PD0 / PD1; all AF9. */
#ifndef NSM_STM32_CAN_PINS
#define NSM_STM32_CAN_PINS 0
#endif
#ifndef NSM_STM32_CAN_BITRATE
#define NSM_STM32_CAN_BITRATE 1000000u
#endif
/** Bit timing at the nominal PCLK1 (42 MHz): 42 MHz / 3 = 14 MHz time quanta,
 *  1 + 11 + 2 = 14 tq per bit = 1 Mbit/s, sample point 12/14 = 85.7 %, SJW 2 tq (= BS2, the most
 *  it may be): oscillator tolerance +-0.556 % per node (SJW 1: +-0.357 %; tools/stm32/can_timing.py,
 *  docs/ports.md). Only with the HSE crystal: without it the board stays off the bus (main.c). */
#ifndef NSM_STM32_CAN_BRP
#define NSM_STM32_CAN_BRP 3u
#endif
#ifndef NSM_STM32_CAN_BS1
#define NSM_STM32_CAN_BS1 11u
#endif
#ifndef NSM_STM32_CAN_BS2
#define NSM_STM32_CAN_BS2 2u
#endif
#ifndef NSM_STM32_CAN_SJW
#define NSM_STM32_CAN_SJW 2u
#endif
/** Node ids of the two drives: 11-bit ids node << 5 | cmd are accepted into FIFO 0. */
#ifndef NSM_STM32_CAN_NODE_A
#define NSM_STM32_CAN_NODE_A 1u
#endif
#ifndef NSM_STM32_CAN_NODE_B
#define NSM_STM32_CAN_NODE_B 2u
#endif
/** 1: internal loopback + silent (bench self-test without a bus). */
#ifndef NSM_STM32_CAN_LOOPBACK
#define NSM_STM32_CAN_LOOPBACK 0
#endif
/** Received-frame ring between the RX interrupt and the tick (power of two). */
#ifndef NSM_STM32_CAN_RX_RING
#define NSM_STM32_CAN_RX_RING 32u
#endif
/** Bounded wait for INAK/SLAK transitions, microseconds. */
#ifndef NSM_STM32_CAN_TIMEOUT_US
#define NSM_STM32_CAN_TIMEOUT_US 2000u
#endif

/* ------------------------------------------------------------ watchdog */
/** IWDG: LSI (32 kHz nominal, 17..47 kHz over parts and temperature) / 4,
 *  reload 120: 15 ms nominal (10.2..28 ms). */
#ifndef NSM_STM32_IWDG_PR
#define NSM_STM32_IWDG_PR 0u
#endif
#ifndef NSM_STM32_IWDG_RELOAD
#define NSM_STM32_IWDG_RELOAD 120u
#endif
/** 1: stop the IWDG (and TIM2) while a debugger halts the core. */
#ifndef NSM_STM32_DEBUG_FREEZE
#define NSM_STM32_DEBUG_FREEZE 1
#endif

/* ------------------------------------------------------------ fault LED */
/** Fault LED: port index (0 = A, 1 = B, 2 = C, 3 = D), pin, level for "on". */
#ifndef NSM_STM32_LED_PORT
#define NSM_STM32_LED_PORT 2u
#endif
#ifndef NSM_STM32_LED_PIN
#define NSM_STM32_LED_PIN 13u
#endif
#ifndef NSM_STM32_LED_ACTIVE_HIGH
#define NSM_STM32_LED_ACTIVE_HIGH 1
#endif

/* ------------------------------------------------------------------ log */
/** USART1 on PA9 (TX) / PA10 (RX), AF7. */
#ifndef NSM_STM32_UART_BAUD
#define NSM_STM32_UART_BAUD 115200u
#endif
/** Log ring (power of two); a full ring drops characters and counts them. */
#ifndef NSM_STM32_LOG_RING
#define NSM_STM32_LOG_RING 1024u
#endif
/** 1: also write log lines through ARM semihosting (QEMU with
 *  -semihosting-config enable=on). Hangs real hardware without a debugger. */
#ifndef NSM_STM32_SEMIHOSTING
#define NSM_STM32_SEMIHOSTING 0
#endif
/** Status line period in ticks. */
#ifndef NSM_STM32_STATUS_TICKS
#define NSM_STM32_STATUS_TICKS 1000u
#endif

/* ------------------------------------------------- interrupt priorities */
/** Priorities (0 = most urgent; 4 bits, all preemption). SysTick extends the
 *  cycle counter and must not be held off for 100 ms: most urgent. The CAN RX
 *  FIFO has only 3 slots, so its interrupt preempts the control tick. */
#define NSM_STM32_PRIO_SYSTICK 1u
#define NSM_STM32_PRIO_CAN_RX 4u
#define NSM_STM32_PRIO_TICK 6u
/** PendSV: the tick's housekeeping (nsm_app_tick_housekeeping), pended by the tick, below it. */
#define NSM_STM32_PRIO_HOUSEKEEPING 10u
#define NSM_STM32_PRIO_UART 12u

#endif /* BOARD_CONFIG_H */
