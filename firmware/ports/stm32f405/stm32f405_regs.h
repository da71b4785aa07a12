/**
 * @file stm32f405_regs.h
 * The STM32F405 registers this port uses, and nothing else (ST's CMSIS
 * headers are not available to the project).
 *
 * Naming is mechanical so that tests/python/test_stm32_svd.py can check every
 * definition against the vendor's SVD file (STM32F41x.svd in the pyocd wheel):
 *   P_BASE                 peripheral base address       (SVD peripheral P)
 *   P_R_OFFSET             register offset from P_BASE   (SVD register R of P)
 *   P_R_F_Pos, P_R_F_Msk   bit field F of register R     (SVD field F)
 *   P_R_F_Pos(n), _Width   per-index fields F<n> (GPIO pins, ...)
 *   P_IRQn                 interrupt number              (SVD interrupt P_IRQ)
 * A register prefix P without its own P_BASE (GPIO) is a family: its offsets
 * and fields hold for every P<x>_BASE defined here (GPIOA..GPIOD).
 * The Cortex-M4 core registers (SCB, SysTick, DWT, CoreDebug, FPU) are not in
 * ST's SVD; the test checks them against the ARMv7-M Architecture Reference
 * Manual values it carries.
 * Every value is a plain hex literal or a shift of one, so the test can
 * evaluate it without a C compiler.
 */
#ifndef STM32F405_REGS_H
#define STM32F405_REGS_H

#include <stdint.h>

/** A memory-mapped 32-bit register at an absolute address. */
#define NSM_REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
/** A memory-mapped 8-bit register (NVIC priority bytes). */
#define NSM_REG8(addr) (*(volatile uint8_t *)(uintptr_t)(addr))

/* ------------------------------------------------------------------ RCC */
#define RCC_BASE 0x40023800u
#define RCC_CR_OFFSET 0x00u
#define RCC_CR_HSION_Pos 0u
#define RCC_CR_HSION_Msk (0x1u << RCC_CR_HSION_Pos)
#define RCC_CR_HSIRDY_Pos 1u
#define RCC_CR_HSIRDY_Msk (0x1u << RCC_CR_HSIRDY_Pos)
#define RCC_CR_HSEON_Pos 16u
#define RCC_CR_HSEON_Msk (0x1u << RCC_CR_HSEON_Pos)
#define RCC_CR_HSERDY_Pos 17u
#define RCC_CR_HSERDY_Msk (0x1u << RCC_CR_HSERDY_Pos)
#define RCC_CR_HSEBYP_Pos 18u
#define RCC_CR_HSEBYP_Msk (0x1u << RCC_CR_HSEBYP_Pos)
#define RCC_CR_CSSON_Pos 19u
#define RCC_CR_CSSON_Msk (0x1u << RCC_CR_CSSON_Pos)
#define RCC_CR_PLLON_Pos 24u
#define RCC_CR_PLLON_Msk (0x1u << RCC_CR_PLLON_Pos)
#define RCC_CR_PLLRDY_Pos 25u
#define RCC_CR_PLLRDY_Msk (0x1u << RCC_CR_PLLRDY_Pos)

#define RCC_PLLCFGR_OFFSET 0x04u
#define RCC_PLLCFGR_PLLM_Pos 0u
#define RCC_PLLCFGR_PLLM_Msk (0x3Fu << RCC_PLLCFGR_PLLM_Pos)
#define RCC_PLLCFGR_PLLN_Pos 6u
#define RCC_PLLCFGR_PLLN_Msk (0x1FFu << RCC_PLLCFGR_PLLN_Pos)
#define RCC_PLLCFGR_PLLP_Pos 16u
#define RCC_PLLCFGR_PLLP_Msk (0x3u << RCC_PLLCFGR_PLLP_Pos)
#define RCC_PLLCFGR_PLLSRC_Pos 22u
#define RCC_PLLCFGR_PLLSRC_Msk (0x1u << RCC_PLLCFGR_PLLSRC_Pos)
#define RCC_PLLCFGR_PLLQ_Pos 24u
#define RCC_PLLCFGR_PLLQ_Msk (0xFu << RCC_PLLCFGR_PLLQ_Pos)

#define RCC_CFGR_OFFSET 0x08u
#define RCC_CFGR_SW_Pos 0u
#define RCC_CFGR_SW_Msk (0x3u << RCC_CFGR_SW_Pos)
#define RCC_CFGR_SWS_Pos 2u
#define RCC_CFGR_SWS_Msk (0x3u << RCC_CFGR_SWS_Pos)
#define RCC_CFGR_HPRE_Pos 4u
#define RCC_CFGR_HPRE_Msk (0xFu << RCC_CFGR_HPRE_Pos)
#define RCC_CFGR_PPRE1_Pos 10u
#define RCC_CFGR_PPRE1_Msk (0x7u << RCC_CFGR_PPRE1_Pos)
#define RCC_CFGR_PPRE2_Pos 13u
#define RCC_CFGR_PPRE2_Msk (0x7u << RCC_CFGR_PPRE2_Pos)

#define RCC_CIR_OFFSET 0x0Cu
#define RCC_CIR_CSSC_Pos 23u
#define RCC_CIR_CSSC_Msk (0x1u << RCC_CIR_CSSC_Pos)

#define RCC_AHB1ENR_OFFSET 0x30u
#define RCC_AHB1ENR_GPIOAEN_Pos 0u
#define RCC_AHB1ENR_GPIOAEN_Msk (0x1u << RCC_AHB1ENR_GPIOAEN_Pos)
#define RCC_AHB1ENR_GPIOBEN_Pos 1u
#define RCC_AHB1ENR_GPIOBEN_Msk (0x1u << RCC_AHB1ENR_GPIOBEN_Pos)
#define RCC_AHB1ENR_GPIOCEN_Pos 2u
#define RCC_AHB1ENR_GPIOCEN_Msk (0x1u << RCC_AHB1ENR_GPIOCEN_Pos)
#define RCC_AHB1ENR_GPIODEN_Pos 3u
#define RCC_AHB1ENR_GPIODEN_Msk (0x1u << RCC_AHB1ENR_GPIODEN_Pos)
/* GPIOxEN of port x (0 = A) is bit x. */

#define RCC_APB1RSTR_OFFSET 0x20u
#define RCC_APB1RSTR_CAN1RST_Pos 25u
#define RCC_APB1RSTR_CAN1RST_Msk (0x1u << RCC_APB1RSTR_CAN1RST_Pos)

#define RCC_APB1ENR_OFFSET 0x40u
#define RCC_APB1ENR_TIM2EN_Pos 0u
#define RCC_APB1ENR_TIM2EN_Msk (0x1u << RCC_APB1ENR_TIM2EN_Pos)
#define RCC_APB1ENR_USART2EN_Pos 17u
#define RCC_APB1ENR_USART2EN_Msk (0x1u << RCC_APB1ENR_USART2EN_Pos)
#define RCC_APB1ENR_CAN1EN_Pos 25u
#define RCC_APB1ENR_CAN1EN_Msk (0x1u << RCC_APB1ENR_CAN1EN_Pos)
#define RCC_APB1ENR_PWREN_Pos 28u
#define RCC_APB1ENR_PWREN_Msk (0x1u << RCC_APB1ENR_PWREN_Pos)

#define RCC_APB2ENR_OFFSET 0x44u
#define RCC_APB2ENR_USART1EN_Pos 4u
#define RCC_APB2ENR_USART1EN_Msk (0x1u << RCC_APB2ENR_USART1EN_Pos)

#define RCC_CSR_OFFSET 0x74u
#define RCC_CSR_LSION_Pos 0u
#define RCC_CSR_LSION_Msk (0x1u << RCC_CSR_LSION_Pos)
#define RCC_CSR_RMVF_Pos 24u
#define RCC_CSR_RMVF_Msk (0x1u << RCC_CSR_RMVF_Pos)
#define RCC_CSR_BORRSTF_Pos 25u
#define RCC_CSR_BORRSTF_Msk (0x1u << RCC_CSR_BORRSTF_Pos)
#define RCC_CSR_PADRSTF_Pos 26u
#define RCC_CSR_PADRSTF_Msk (0x1u << RCC_CSR_PADRSTF_Pos)
#define RCC_CSR_PORRSTF_Pos 27u
#define RCC_CSR_PORRSTF_Msk (0x1u << RCC_CSR_PORRSTF_Pos)
#define RCC_CSR_SFTRSTF_Pos 28u
#define RCC_CSR_SFTRSTF_Msk (0x1u << RCC_CSR_SFTRSTF_Pos)
#define RCC_CSR_WDGRSTF_Pos 29u
#define RCC_CSR_WDGRSTF_Msk (0x1u << RCC_CSR_WDGRSTF_Pos)
#define RCC_CSR_WWDGRSTF_Pos 30u
#define RCC_CSR_WWDGRSTF_Msk (0x1u << RCC_CSR_WWDGRSTF_Pos)
#define RCC_CSR_LPWRRSTF_Pos 31u
#define RCC_CSR_LPWRRSTF_Msk (0x1u << RCC_CSR_LPWRRSTF_Pos)

#define RCC_CR NSM_REG32(RCC_BASE + RCC_CR_OFFSET)
#define RCC_PLLCFGR NSM_REG32(RCC_BASE + RCC_PLLCFGR_OFFSET)
#define RCC_CFGR NSM_REG32(RCC_BASE + RCC_CFGR_OFFSET)
#define RCC_CIR NSM_REG32(RCC_BASE + RCC_CIR_OFFSET)
#define RCC_AHB1ENR NSM_REG32(RCC_BASE + RCC_AHB1ENR_OFFSET)
#define RCC_APB1RSTR NSM_REG32(RCC_BASE + RCC_APB1RSTR_OFFSET)
#define RCC_APB1ENR NSM_REG32(RCC_BASE + RCC_APB1ENR_OFFSET)
#define RCC_APB2ENR NSM_REG32(RCC_BASE + RCC_APB2ENR_OFFSET)
#define RCC_CSR NSM_REG32(RCC_BASE + RCC_CSR_OFFSET)

/* ---------------------------------------------------- FLASH interface */
#define FLASH_BASE 0x40023C00u
#define FLASH_ACR_OFFSET 0x00u
#define FLASH_ACR_LATENCY_Pos 0u
#define FLASH_ACR_LATENCY_Msk (0x7u << FLASH_ACR_LATENCY_Pos)
#define FLASH_ACR_PRFTEN_Pos 8u
#define FLASH_ACR_PRFTEN_Msk (0x1u << FLASH_ACR_PRFTEN_Pos)
#define FLASH_ACR_ICEN_Pos 9u
#define FLASH_ACR_ICEN_Msk (0x1u << FLASH_ACR_ICEN_Pos)
#define FLASH_ACR_DCEN_Pos 10u
#define FLASH_ACR_DCEN_Msk (0x1u << FLASH_ACR_DCEN_Pos)
#define FLASH_ACR_ICRST_Pos 11u
#define FLASH_ACR_ICRST_Msk (0x1u << FLASH_ACR_ICRST_Pos)
#define FLASH_ACR_DCRST_Pos 12u
#define FLASH_ACR_DCRST_Msk (0x1u << FLASH_ACR_DCRST_Pos)
#define FLASH_ACR NSM_REG32(FLASH_BASE + FLASH_ACR_OFFSET)
#define FLASH_KEYR_OFFSET 0x04u
#define FLASH_KEYR NSM_REG32(FLASH_BASE + FLASH_KEYR_OFFSET)
/* RM0090 rev 19, 3.9.2: the unlock sequence of FLASH_CR */
#define FLASH_KEY1 0x45670123u
#define FLASH_KEY2 0xCDEF89ABu
#define FLASH_SR_OFFSET 0x0Cu
#define FLASH_SR_EOP_Pos 0u
#define FLASH_SR_EOP_Msk (0x1u << FLASH_SR_EOP_Pos)
#define FLASH_SR_OPERR_Pos 1u
#define FLASH_SR_OPERR_Msk (0x1u << FLASH_SR_OPERR_Pos)
#define FLASH_SR_WRPERR_Pos 4u
#define FLASH_SR_WRPERR_Msk (0x1u << FLASH_SR_WRPERR_Pos)
#define FLASH_SR_PGAERR_Pos 5u
#define FLASH_SR_PGAERR_Msk (0x1u << FLASH_SR_PGAERR_Pos)
#define FLASH_SR_PGPERR_Pos 6u
#define FLASH_SR_PGPERR_Msk (0x1u << FLASH_SR_PGPERR_Pos)
#define FLASH_SR_PGSERR_Pos 7u
#define FLASH_SR_PGSERR_Msk (0x1u << FLASH_SR_PGSERR_Pos)
#define FLASH_SR_BSY_Pos 16u
#define FLASH_SR_BSY_Msk (0x1u << FLASH_SR_BSY_Pos)
#define FLASH_SR NSM_REG32(FLASH_BASE + FLASH_SR_OFFSET)
#define FLASH_CR_OFFSET 0x10u
#define FLASH_CR_PG_Pos 0u
#define FLASH_CR_PG_Msk (0x1u << FLASH_CR_PG_Pos)
#define FLASH_CR_SER_Pos 1u
#define FLASH_CR_SER_Msk (0x1u << FLASH_CR_SER_Pos)
#define FLASH_CR_SNB_Pos 3u
#define FLASH_CR_SNB_Msk (0xFu << FLASH_CR_SNB_Pos)
#define FLASH_CR_PSIZE_Pos 8u
#define FLASH_CR_PSIZE_Msk (0x3u << FLASH_CR_PSIZE_Pos)
#define FLASH_CR_STRT_Pos 16u
#define FLASH_CR_STRT_Msk (0x1u << FLASH_CR_STRT_Pos)
#define FLASH_CR_LOCK_Pos 31u
#define FLASH_CR_LOCK_Msk (0x1u << FLASH_CR_LOCK_Pos)
#define FLASH_CR NSM_REG32(FLASH_BASE + FLASH_CR_OFFSET)

/* ------------------------------------------------------------------ PWR */
#define PWR_BASE 0x40007000u
#define PWR_CR_OFFSET 0x00u
/* VOS (regulator scale 1, needed above 144 MHz) is missing from ST's SVD;
 * RM0090 rev 19, 5.4.1 puts it at bit 14. The SVD test knows this gap. */
#define PWR_CR_VOS_Pos 14u
#define PWR_CR_VOS_Msk (0x1u << PWR_CR_VOS_Pos)
#define PWR_CR NSM_REG32(PWR_BASE + PWR_CR_OFFSET)

/* ----------------------------------------------------------------- GPIO */
#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIOC_BASE 0x40020800u
#define GPIOD_BASE 0x40020C00u
/** Distance between GPIO ports: port x is at GPIOA_BASE + x * stride. */
#define GPIO_PORT_STRIDE 0x400u
#define GPIO_MODER_OFFSET 0x00u
#define GPIO_MODER_MODER_Pos(n) (2u * (n))
#define GPIO_MODER_MODER_Width 2u
#define GPIO_OTYPER_OFFSET 0x04u
#define GPIO_OTYPER_OT_Pos(n) (n)
#define GPIO_OTYPER_OT_Width 1u
#define GPIO_OSPEEDR_OFFSET 0x08u
#define GPIO_OSPEEDR_OSPEEDR_Pos(n) (2u * (n))
#define GPIO_OSPEEDR_OSPEEDR_Width 2u
#define GPIO_PUPDR_OFFSET 0x0Cu
#define GPIO_PUPDR_PUPDR_Pos(n) (2u * (n))
#define GPIO_PUPDR_PUPDR_Width 2u
#define GPIO_BSRR_OFFSET 0x18u
#define GPIO_BSRR_BS_Pos(n) (n)
#define GPIO_BSRR_BS_Width 1u
#define GPIO_BSRR_BR_Pos(n) (16u + (n))
#define GPIO_BSRR_BR_Width 1u
#define GPIO_AFRL_OFFSET 0x20u
#define GPIO_AFRL_AFRL_Pos(n) (4u * (n))
#define GPIO_AFRL_AFRL_Width 4u
#define GPIO_AFRH_OFFSET 0x24u
#define GPIO_AFRH_AFRH_Pos(n) (4u * ((n) - 8u))
#define GPIO_AFRH_AFRH_Width 4u

/** GPIO register R of the port whose base address is b. */
#define GPIO_REG(b, R) NSM_REG32((b) + GPIO_##R##_OFFSET)

/* ------------------------------------------------------------------ TIM2 */
#define TIM2_BASE 0x40000000u
#define TIM2_IRQn 28u
#define TIM2_CR1_OFFSET 0x00u
#define TIM2_CR1_CEN_Pos 0u
#define TIM2_CR1_CEN_Msk (0x1u << TIM2_CR1_CEN_Pos)
#define TIM2_CR1_URS_Pos 2u
#define TIM2_CR1_URS_Msk (0x1u << TIM2_CR1_URS_Pos)
#define TIM2_DIER_OFFSET 0x0Cu
#define TIM2_DIER_UIE_Pos 0u
#define TIM2_DIER_UIE_Msk (0x1u << TIM2_DIER_UIE_Pos)
#define TIM2_SR_OFFSET 0x10u
#define TIM2_SR_UIF_Pos 0u
#define TIM2_SR_UIF_Msk (0x1u << TIM2_SR_UIF_Pos)
#define TIM2_EGR_OFFSET 0x14u
#define TIM2_EGR_UG_Pos 0u
#define TIM2_EGR_UG_Msk (0x1u << TIM2_EGR_UG_Pos)
#define TIM2_CNT_OFFSET 0x24u
#define TIM2_PSC_OFFSET 0x28u
#define TIM2_ARR_OFFSET 0x2Cu
#define TIM2_CR1 NSM_REG32(TIM2_BASE + TIM2_CR1_OFFSET)
#define TIM2_DIER NSM_REG32(TIM2_BASE + TIM2_DIER_OFFSET)
#define TIM2_SR NSM_REG32(TIM2_BASE + TIM2_SR_OFFSET)
#define TIM2_EGR NSM_REG32(TIM2_BASE + TIM2_EGR_OFFSET)
#define TIM2_CNT NSM_REG32(TIM2_BASE + TIM2_CNT_OFFSET)
#define TIM2_PSC NSM_REG32(TIM2_BASE + TIM2_PSC_OFFSET)
#define TIM2_ARR NSM_REG32(TIM2_BASE + TIM2_ARR_OFFSET)

/* ----------------------------------------------------------------- bxCAN1 */
#define CAN1_BASE 0x40006400u
#define CAN1_TX_IRQn 19u
#define CAN1_RX0_IRQn 20u
#define CAN1_SCE_IRQn 22u
#define CAN1_MCR_OFFSET 0x000u
#define CAN1_MCR_INRQ_Pos 0u
#define CAN1_MCR_INRQ_Msk (0x1u << CAN1_MCR_INRQ_Pos)
#define CAN1_MCR_SLEEP_Pos 1u
#define CAN1_MCR_SLEEP_Msk (0x1u << CAN1_MCR_SLEEP_Pos)
#define CAN1_MCR_TXFP_Pos 2u
#define CAN1_MCR_TXFP_Msk (0x1u << CAN1_MCR_TXFP_Pos)
#define CAN1_MCR_RFLM_Pos 3u
#define CAN1_MCR_RFLM_Msk (0x1u << CAN1_MCR_RFLM_Pos)
#define CAN1_MCR_NART_Pos 4u
#define CAN1_MCR_NART_Msk (0x1u << CAN1_MCR_NART_Pos)
#define CAN1_MCR_AWUM_Pos 5u
#define CAN1_MCR_AWUM_Msk (0x1u << CAN1_MCR_AWUM_Pos)
#define CAN1_MCR_ABOM_Pos 6u
#define CAN1_MCR_ABOM_Msk (0x1u << CAN1_MCR_ABOM_Pos)
#define CAN1_MCR_TTCM_Pos 7u
#define CAN1_MCR_TTCM_Msk (0x1u << CAN1_MCR_TTCM_Pos)
#define CAN1_MCR_RESET_Pos 15u
#define CAN1_MCR_RESET_Msk (0x1u << CAN1_MCR_RESET_Pos)
#define CAN1_MCR_DBF_Pos 16u
#define CAN1_MCR_DBF_Msk (0x1u << CAN1_MCR_DBF_Pos)

#define CAN1_MSR_OFFSET 0x004u
#define CAN1_MSR_INAK_Pos 0u
#define CAN1_MSR_INAK_Msk (0x1u << CAN1_MSR_INAK_Pos)
#define CAN1_MSR_SLAK_Pos 1u
#define CAN1_MSR_SLAK_Msk (0x1u << CAN1_MSR_SLAK_Pos)

#define CAN1_TSR_OFFSET 0x008u
#define CAN1_TSR_RQCP0_Pos 0u
#define CAN1_TSR_RQCP0_Msk (0x1u << CAN1_TSR_RQCP0_Pos)
#define CAN1_TSR_TXOK0_Pos 1u
#define CAN1_TSR_TXOK0_Msk (0x1u << CAN1_TSR_TXOK0_Pos)
#define CAN1_TSR_ABRQ0_Pos 7u
#define CAN1_TSR_ABRQ0_Msk (0x1u << CAN1_TSR_ABRQ0_Pos)
#define CAN1_TSR_RQCP1_Pos 8u
#define CAN1_TSR_RQCP1_Msk (0x1u << CAN1_TSR_RQCP1_Pos)
#define CAN1_TSR_TXOK1_Pos 9u
#define CAN1_TSR_TXOK1_Msk (0x1u << CAN1_TSR_TXOK1_Pos)
#define CAN1_TSR_ABRQ1_Pos 15u
#define CAN1_TSR_ABRQ1_Msk (0x1u << CAN1_TSR_ABRQ1_Pos)
#define CAN1_TSR_RQCP2_Pos 16u
#define CAN1_TSR_RQCP2_Msk (0x1u << CAN1_TSR_RQCP2_Pos)
#define CAN1_TSR_TXOK2_Pos 17u
#define CAN1_TSR_TXOK2_Msk (0x1u << CAN1_TSR_TXOK2_Pos)
#define CAN1_TSR_ABRQ2_Pos 23u
#define CAN1_TSR_ABRQ2_Msk (0x1u << CAN1_TSR_ABRQ2_Pos)
#define CAN1_TSR_CODE_Pos 24u
#define CAN1_TSR_CODE_Msk (0x3u << CAN1_TSR_CODE_Pos)
#define CAN1_TSR_TME0_Pos 26u
#define CAN1_TSR_TME0_Msk (0x1u << CAN1_TSR_TME0_Pos)
#define CAN1_TSR_TME1_Pos 27u
#define CAN1_TSR_TME1_Msk (0x1u << CAN1_TSR_TME1_Pos)
#define CAN1_TSR_TME2_Pos 28u
#define CAN1_TSR_TME2_Msk (0x1u << CAN1_TSR_TME2_Pos)

#define CAN1_RF0R_OFFSET 0x00Cu
#define CAN1_RF0R_FMP0_Pos 0u
#define CAN1_RF0R_FMP0_Msk (0x3u << CAN1_RF0R_FMP0_Pos)
#define CAN1_RF0R_FULL0_Pos 3u
#define CAN1_RF0R_FULL0_Msk (0x1u << CAN1_RF0R_FULL0_Pos)
#define CAN1_RF0R_FOVR0_Pos 4u
#define CAN1_RF0R_FOVR0_Msk (0x1u << CAN1_RF0R_FOVR0_Pos)
#define CAN1_RF0R_RFOM0_Pos 5u
#define CAN1_RF0R_RFOM0_Msk (0x1u << CAN1_RF0R_RFOM0_Pos)

#define CAN1_IER_OFFSET 0x014u
#define CAN1_IER_FMPIE0_Pos 1u
#define CAN1_IER_FMPIE0_Msk (0x1u << CAN1_IER_FMPIE0_Pos)
#define CAN1_IER_FOVIE0_Pos 3u
#define CAN1_IER_FOVIE0_Msk (0x1u << CAN1_IER_FOVIE0_Pos)

#define CAN1_ESR_OFFSET 0x018u
#define CAN1_ESR_EWGF_Pos 0u
#define CAN1_ESR_EWGF_Msk (0x1u << CAN1_ESR_EWGF_Pos)
#define CAN1_ESR_EPVF_Pos 1u
#define CAN1_ESR_EPVF_Msk (0x1u << CAN1_ESR_EPVF_Pos)
#define CAN1_ESR_BOFF_Pos 2u
#define CAN1_ESR_BOFF_Msk (0x1u << CAN1_ESR_BOFF_Pos)
#define CAN1_ESR_LEC_Pos 4u
#define CAN1_ESR_LEC_Msk (0x7u << CAN1_ESR_LEC_Pos)
#define CAN1_ESR_TEC_Pos 16u
#define CAN1_ESR_TEC_Msk (0xFFu << CAN1_ESR_TEC_Pos)
#define CAN1_ESR_REC_Pos 24u
#define CAN1_ESR_REC_Msk (0xFFu << CAN1_ESR_REC_Pos)

#define CAN1_BTR_OFFSET 0x01Cu
#define CAN1_BTR_BRP_Pos 0u
#define CAN1_BTR_BRP_Msk (0x3FFu << CAN1_BTR_BRP_Pos)
#define CAN1_BTR_TS1_Pos 16u
#define CAN1_BTR_TS1_Msk (0xFu << CAN1_BTR_TS1_Pos)
#define CAN1_BTR_TS2_Pos 20u
#define CAN1_BTR_TS2_Msk (0x7u << CAN1_BTR_TS2_Pos)
#define CAN1_BTR_SJW_Pos 24u
#define CAN1_BTR_SJW_Msk (0x3u << CAN1_BTR_SJW_Pos)
#define CAN1_BTR_LBKM_Pos 30u
#define CAN1_BTR_LBKM_Msk (0x1u << CAN1_BTR_LBKM_Pos)
#define CAN1_BTR_SILM_Pos 31u
#define CAN1_BTR_SILM_Msk (0x1u << CAN1_BTR_SILM_Pos)

/* TX mailboxes 0..2 (identical layout; the field macros of mailbox 0 hold for all). */
#define CAN1_TI0R_OFFSET 0x180u
#define CAN1_TDT0R_OFFSET 0x184u
#define CAN1_TDL0R_OFFSET 0x188u
#define CAN1_TDH0R_OFFSET 0x18Cu
#define CAN1_TI1R_OFFSET 0x190u
#define CAN1_TDT1R_OFFSET 0x194u
#define CAN1_TDL1R_OFFSET 0x198u
#define CAN1_TDH1R_OFFSET 0x19Cu
#define CAN1_TI2R_OFFSET 0x1A0u
#define CAN1_TDT2R_OFFSET 0x1A4u
#define CAN1_TDL2R_OFFSET 0x1A8u
#define CAN1_TDH2R_OFFSET 0x1ACu
#define CAN1_TI0R_TXRQ_Pos 0u
#define CAN1_TI0R_TXRQ_Msk (0x1u << CAN1_TI0R_TXRQ_Pos)
#define CAN1_TI0R_RTR_Pos 1u
#define CAN1_TI0R_RTR_Msk (0x1u << CAN1_TI0R_RTR_Pos)
#define CAN1_TI0R_IDE_Pos 2u
#define CAN1_TI0R_IDE_Msk (0x1u << CAN1_TI0R_IDE_Pos)
#define CAN1_TI0R_STID_Pos 21u
#define CAN1_TI0R_STID_Msk (0x7FFu << CAN1_TI0R_STID_Pos)
#define CAN1_TDT0R_DLC_Pos 0u
#define CAN1_TDT0R_DLC_Msk (0xFu << CAN1_TDT0R_DLC_Pos)

/* RX FIFO 0 output mailbox. */
#define CAN1_RI0R_OFFSET 0x1B0u
#define CAN1_RDT0R_OFFSET 0x1B4u
#define CAN1_RDL0R_OFFSET 0x1B8u
#define CAN1_RDH0R_OFFSET 0x1BCu
#define CAN1_RI0R_RTR_Pos 1u
#define CAN1_RI0R_RTR_Msk (0x1u << CAN1_RI0R_RTR_Pos)
#define CAN1_RI0R_IDE_Pos 2u
#define CAN1_RI0R_IDE_Msk (0x1u << CAN1_RI0R_IDE_Pos)
#define CAN1_RI0R_STID_Pos 21u
#define CAN1_RI0R_STID_Msk (0x7FFu << CAN1_RI0R_STID_Pos)
#define CAN1_RDT0R_DLC_Pos 0u
#define CAN1_RDT0R_DLC_Msk (0xFu << CAN1_RDT0R_DLC_Pos)
#define CAN1_RDT0R_FMI_Pos 8u
#define CAN1_RDT0R_FMI_Msk (0xFFu << CAN1_RDT0R_FMI_Pos)

/* Filters (banks 0 and 1 only; bank n bit n in FM1R/FS1R/FFA1R/FA1R). */
#define CAN1_FMR_OFFSET 0x200u
#define CAN1_FMR_FINIT_Pos 0u
#define CAN1_FMR_FINIT_Msk (0x1u << CAN1_FMR_FINIT_Pos)
#define CAN1_FMR_CAN2SB_Pos 8u
#define CAN1_FMR_CAN2SB_Msk (0x3Fu << CAN1_FMR_CAN2SB_Pos)
#define CAN1_FM1R_OFFSET 0x204u
#define CAN1_FM1R_FBM_Pos(n) (n)
#define CAN1_FM1R_FBM_Width 1u
#define CAN1_FS1R_OFFSET 0x20Cu
#define CAN1_FS1R_FSC_Pos(n) (n)
#define CAN1_FS1R_FSC_Width 1u
#define CAN1_FFA1R_OFFSET 0x214u
#define CAN1_FFA1R_FFA_Pos(n) (n)
#define CAN1_FFA1R_FFA_Width 1u
#define CAN1_FA1R_OFFSET 0x21Cu
#define CAN1_FA1R_FACT_Pos(n) (n)
#define CAN1_FA1R_FACT_Width 1u
#define CAN1_F0R1_OFFSET 0x240u
#define CAN1_F0R2_OFFSET 0x244u
#define CAN1_F1R1_OFFSET 0x248u
#define CAN1_F1R2_OFFSET 0x24Cu
#define CAN1_F2R1_OFFSET 0x250u
#define CAN1_F2R2_OFFSET 0x254u
/* In 32-bit scale the filter words have the layout of RI0R (STID, IDE, RTR). */

#define CAN1_REG(off) NSM_REG32(CAN1_BASE + (off))
#define CAN1_MCR CAN1_REG(CAN1_MCR_OFFSET)
#define CAN1_MSR CAN1_REG(CAN1_MSR_OFFSET)
#define CAN1_TSR CAN1_REG(CAN1_TSR_OFFSET)
#define CAN1_RF0R CAN1_REG(CAN1_RF0R_OFFSET)
#define CAN1_IER CAN1_REG(CAN1_IER_OFFSET)
#define CAN1_ESR CAN1_REG(CAN1_ESR_OFFSET)
#define CAN1_BTR CAN1_REG(CAN1_BTR_OFFSET)
#define CAN1_RI0R CAN1_REG(CAN1_RI0R_OFFSET)
#define CAN1_RDT0R CAN1_REG(CAN1_RDT0R_OFFSET)
#define CAN1_RDL0R CAN1_REG(CAN1_RDL0R_OFFSET)
#define CAN1_RDH0R CAN1_REG(CAN1_RDH0R_OFFSET)
#define CAN1_FMR CAN1_REG(CAN1_FMR_OFFSET)
#define CAN1_FM1R CAN1_REG(CAN1_FM1R_OFFSET)
#define CAN1_FS1R CAN1_REG(CAN1_FS1R_OFFSET)
#define CAN1_FFA1R CAN1_REG(CAN1_FFA1R_OFFSET)
#define CAN1_FA1R CAN1_REG(CAN1_FA1R_OFFSET)

/* ----------------------------------------------------------------- IWDG */
#define IWDG_BASE 0x40003000u
#define IWDG_KR_OFFSET 0x00u
#define IWDG_KR_KEY_Pos 0u
#define IWDG_KR_KEY_Msk (0xFFFFu << IWDG_KR_KEY_Pos)
#define IWDG_PR_OFFSET 0x04u
#define IWDG_PR_PR_Pos 0u
#define IWDG_PR_PR_Msk (0x7u << IWDG_PR_PR_Pos)
#define IWDG_RLR_OFFSET 0x08u
#define IWDG_RLR_RL_Pos 0u
#define IWDG_RLR_RL_Msk (0xFFFu << IWDG_RLR_RL_Pos)
#define IWDG_SR_OFFSET 0x0Cu
#define IWDG_SR_PVU_Pos 0u
#define IWDG_SR_PVU_Msk (0x1u << IWDG_SR_PVU_Pos)
#define IWDG_SR_RVU_Pos 1u
#define IWDG_SR_RVU_Msk (0x1u << IWDG_SR_RVU_Pos)
/* Key values (RM0090 21.4.1). */
#define IWDG_KEY_RELOAD 0xAAAAu
#define IWDG_KEY_UNLOCK 0x5555u
#define IWDG_KEY_START 0xCCCCu
#define IWDG_KR NSM_REG32(IWDG_BASE + IWDG_KR_OFFSET)
#define IWDG_PR NSM_REG32(IWDG_BASE + IWDG_PR_OFFSET)
#define IWDG_RLR NSM_REG32(IWDG_BASE + IWDG_RLR_OFFSET)
#define IWDG_SR NSM_REG32(IWDG_BASE + IWDG_SR_OFFSET)

/* ---------------------------------------------------------------- USART1 */
#define USART1_BASE 0x40011000u
#define USART1_IRQn 37u
#define USART1_SR_OFFSET 0x00u
#define USART1_SR_ORE_Pos 3u
#define USART1_SR_ORE_Msk (0x1u << USART1_SR_ORE_Pos)
#define USART1_SR_TC_Pos 6u
#define USART1_SR_TC_Msk (0x1u << USART1_SR_TC_Pos)
#define USART1_SR_TXE_Pos 7u
#define USART1_SR_TXE_Msk (0x1u << USART1_SR_TXE_Pos)
#define USART1_DR_OFFSET 0x04u
#define USART1_BRR_OFFSET 0x08u
#define USART1_BRR_DIV_Fraction_Pos 0u
#define USART1_BRR_DIV_Fraction_Msk (0xFu << USART1_BRR_DIV_Fraction_Pos)
#define USART1_BRR_DIV_Mantissa_Pos 4u
#define USART1_BRR_DIV_Mantissa_Msk (0xFFFu << USART1_BRR_DIV_Mantissa_Pos)
#define USART1_CR1_OFFSET 0x0Cu
#define USART1_CR1_RE_Pos 2u
#define USART1_CR1_RE_Msk (0x1u << USART1_CR1_RE_Pos)
#define USART1_CR1_TE_Pos 3u
#define USART1_CR1_TE_Msk (0x1u << USART1_CR1_TE_Pos)
#define USART1_CR1_TXEIE_Pos 7u
#define USART1_CR1_TXEIE_Msk (0x1u << USART1_CR1_TXEIE_Pos)
#define USART1_CR1_UE_Pos 13u
#define USART1_CR1_UE_Msk (0x1u << USART1_CR1_UE_Pos)
#define USART1_SR NSM_REG32(USART1_BASE + USART1_SR_OFFSET)
#define USART1_DR NSM_REG32(USART1_BASE + USART1_DR_OFFSET)
#define USART1_BRR NSM_REG32(USART1_BASE + USART1_BRR_OFFSET)
#define USART1_CR1 NSM_REG32(USART1_BASE + USART1_CR1_OFFSET)

/* ------------------------------------------ USART2 (the PIL image's SLCAN link, can_pil.c) */
#define USART2_BASE 0x40004400u
#define USART2_IRQn 38u
#define USART2_SR_OFFSET 0x00u
#define USART2_SR_ORE_Pos 3u
#define USART2_SR_ORE_Msk (0x1u << USART2_SR_ORE_Pos)
#define USART2_SR_RXNE_Pos 5u
#define USART2_SR_RXNE_Msk (0x1u << USART2_SR_RXNE_Pos)
#define USART2_SR_TXE_Pos 7u
#define USART2_SR_TXE_Msk (0x1u << USART2_SR_TXE_Pos)
#define USART2_DR_OFFSET 0x04u
#define USART2_BRR_OFFSET 0x08u
#define USART2_CR1_OFFSET 0x0Cu
#define USART2_CR1_RE_Pos 2u
#define USART2_CR1_RE_Msk (0x1u << USART2_CR1_RE_Pos)
#define USART2_CR1_TE_Pos 3u
#define USART2_CR1_TE_Msk (0x1u << USART2_CR1_TE_Pos)
#define USART2_CR1_RXNEIE_Pos 5u
#define USART2_CR1_RXNEIE_Msk (0x1u << USART2_CR1_RXNEIE_Pos)
#define USART2_CR1_UE_Pos 13u
#define USART2_CR1_UE_Msk (0x1u << USART2_CR1_UE_Pos)
#define USART2_SR NSM_REG32(USART2_BASE + USART2_SR_OFFSET)
#define USART2_DR NSM_REG32(USART2_BASE + USART2_DR_OFFSET)
#define USART2_BRR NSM_REG32(USART2_BASE + USART2_BRR_OFFSET)
#define USART2_CR1 NSM_REG32(USART2_BASE + USART2_CR1_OFFSET)

/* --------------------------------------------------------- DBGMCU (DBG) */
#define DBG_BASE 0xE0042000u
#define DBG_DBGMCU_APB1_FZ_OFFSET 0x08u
#define DBG_DBGMCU_APB1_FZ_DBG_TIM2_STOP_Pos 0u
#define DBG_DBGMCU_APB1_FZ_DBG_TIM2_STOP_Msk (0x1u << DBG_DBGMCU_APB1_FZ_DBG_TIM2_STOP_Pos)
/* Spelt DBG_IWDEG_STOP in ST's SVD; the test knows this alias. */
#define DBG_DBGMCU_APB1_FZ_DBG_IWDG_STOP_Pos 12u
#define DBG_DBGMCU_APB1_FZ_DBG_IWDG_STOP_Msk (0x1u << DBG_DBGMCU_APB1_FZ_DBG_IWDG_STOP_Pos)
#define DBG_DBGMCU_APB1_FZ NSM_REG32(DBG_BASE + DBG_DBGMCU_APB1_FZ_OFFSET)

/* ------------------------------------------------------------------ NVIC */
#define NVIC_BASE 0xE000E000u
#define NVIC_ISER0_OFFSET 0x100u
#define NVIC_ISER1_OFFSET 0x104u
#define NVIC_ICER0_OFFSET 0x180u
#define NVIC_ICER1_OFFSET 0x184u
#define NVIC_ISPR0_OFFSET 0x200u
#define NVIC_ISPR1_OFFSET 0x204u
#define NVIC_ICPR0_OFFSET 0x280u
#define NVIC_ICPR1_OFFSET 0x284u
#define NVIC_IPR0_OFFSET 0x400u
/** Interrupt n's enable/pending bit is bit n % 32 of word n / 32 (stride 4 bytes). */
#define NVIC_ISER(n) NSM_REG32(NVIC_BASE + NVIC_ISER0_OFFSET + 4u * ((n) >> 5))
#define NVIC_ICER(n) NSM_REG32(NVIC_BASE + NVIC_ICER0_OFFSET + 4u * ((n) >> 5))
#define NVIC_ISPR(n) NSM_REG32(NVIC_BASE + NVIC_ISPR0_OFFSET + 4u * ((n) >> 5))
#define NVIC_ICPR(n) NSM_REG32(NVIC_BASE + NVIC_ICPR0_OFFSET + 4u * ((n) >> 5))
#define NVIC_BIT(n) (1u << ((n) & 31u))
/** Priority byte of interrupt n (byte-addressable). */
#define NVIC_IPR_BYTE(n) NSM_REG8(NVIC_BASE + NVIC_IPR0_OFFSET + (n))
/** The STM32F4 implements 4 priority bits (the top nibble of each byte). */
#define NVIC_PRIO_BITS 4u

/* ------------------------------------------------ Cortex-M4 core (ARMv7-M) */
#define SCB_BASE 0xE000ED00u
#define SCB_ICSR_OFFSET 0x04u
#define SCB_ICSR_PENDSTSET_Pos 26u
#define SCB_ICSR_PENDSTSET_Msk (0x1u << SCB_ICSR_PENDSTSET_Pos)
#define SCB_ICSR_PENDSVSET_Pos 28u
#define SCB_ICSR_PENDSVSET_Msk (0x1u << SCB_ICSR_PENDSVSET_Pos)
#define SCB_VTOR_OFFSET 0x08u
#define SCB_AIRCR_OFFSET 0x0Cu
#define SCB_AIRCR_PRIGROUP_Pos 8u
#define SCB_AIRCR_PRIGROUP_Msk (0x7u << SCB_AIRCR_PRIGROUP_Pos)
#define SCB_AIRCR_VECTKEY_Pos 16u
#define SCB_AIRCR_VECTKEY_Msk (0xFFFFu << SCB_AIRCR_VECTKEY_Pos)
#define SCB_AIRCR_VECTKEY 0x05FAu
#define SCB_CCR_OFFSET 0x14u
#define SCB_CCR_DIV_0_TRP_Pos 4u
#define SCB_CCR_DIV_0_TRP_Msk (0x1u << SCB_CCR_DIV_0_TRP_Pos)
#define SCB_SHPR3_OFFSET 0x20u
#define SCB_SHPR3_PRI_15_Pos 24u
#define SCB_SHPR3_PRI_15_Msk (0xFFu << SCB_SHPR3_PRI_15_Pos)
#define SCB_SHPR3_PRI_14_Pos 16u
#define SCB_SHPR3_PRI_14_Msk (0xFFu << SCB_SHPR3_PRI_14_Pos)
#define SCB_SHCSR_OFFSET 0x24u
#define SCB_SHCSR_MEMFAULTENA_Pos 16u
#define SCB_SHCSR_MEMFAULTENA_Msk (0x1u << SCB_SHCSR_MEMFAULTENA_Pos)
#define SCB_SHCSR_BUSFAULTENA_Pos 17u
#define SCB_SHCSR_BUSFAULTENA_Msk (0x1u << SCB_SHCSR_BUSFAULTENA_Pos)
#define SCB_SHCSR_USGFAULTENA_Pos 18u
#define SCB_SHCSR_USGFAULTENA_Msk (0x1u << SCB_SHCSR_USGFAULTENA_Pos)
#define SCB_CFSR_OFFSET 0x28u
#define SCB_HFSR_OFFSET 0x2Cu
#define SCB_CPACR_OFFSET 0x88u
#define SCB_CPACR_CP10_Pos 20u
#define SCB_CPACR_CP10_Msk (0x3u << SCB_CPACR_CP10_Pos)
#define SCB_CPACR_CP11_Pos 22u
#define SCB_CPACR_CP11_Msk (0x3u << SCB_CPACR_CP11_Pos)
#define SCB_ICSR NSM_REG32(SCB_BASE + SCB_ICSR_OFFSET)
#define SCB_VTOR NSM_REG32(SCB_BASE + SCB_VTOR_OFFSET)
#define SCB_AIRCR NSM_REG32(SCB_BASE + SCB_AIRCR_OFFSET)
#define SCB_CCR NSM_REG32(SCB_BASE + SCB_CCR_OFFSET)
#define SCB_SHPR3 NSM_REG32(SCB_BASE + SCB_SHPR3_OFFSET)
#define SCB_SHCSR NSM_REG32(SCB_BASE + SCB_SHCSR_OFFSET)
#define SCB_CFSR NSM_REG32(SCB_BASE + SCB_CFSR_OFFSET)
#define SCB_HFSR NSM_REG32(SCB_BASE + SCB_HFSR_OFFSET)
#define SCB_CPACR NSM_REG32(SCB_BASE + SCB_CPACR_OFFSET)

#define SYSTICK_BASE 0xE000E010u
#define SYSTICK_CSR_OFFSET 0x00u
#define SYSTICK_CSR_ENABLE_Pos 0u
#define SYSTICK_CSR_ENABLE_Msk (0x1u << SYSTICK_CSR_ENABLE_Pos)
#define SYSTICK_CSR_TICKINT_Pos 1u
#define SYSTICK_CSR_TICKINT_Msk (0x1u << SYSTICK_CSR_TICKINT_Pos)
#define SYSTICK_CSR_CLKSOURCE_Pos 2u
#define SYSTICK_CSR_CLKSOURCE_Msk (0x1u << SYSTICK_CSR_CLKSOURCE_Pos)
#define SYSTICK_RVR_OFFSET 0x04u
#define SYSTICK_CVR_OFFSET 0x08u
#define SYSTICK_CSR NSM_REG32(SYSTICK_BASE + SYSTICK_CSR_OFFSET)
#define SYSTICK_RVR NSM_REG32(SYSTICK_BASE + SYSTICK_RVR_OFFSET)
#define SYSTICK_CVR NSM_REG32(SYSTICK_BASE + SYSTICK_CVR_OFFSET)

#define DWT_BASE 0xE0001000u
#define DWT_CTRL_OFFSET 0x00u
#define DWT_CTRL_CYCCNTENA_Pos 0u
#define DWT_CTRL_CYCCNTENA_Msk (0x1u << DWT_CTRL_CYCCNTENA_Pos)
#define DWT_CYCCNT_OFFSET 0x04u
#define DWT_CTRL NSM_REG32(DWT_BASE + DWT_CTRL_OFFSET)
#define DWT_CYCCNT NSM_REG32(DWT_BASE + DWT_CYCCNT_OFFSET)

#define COREDEBUG_BASE 0xE000EDF0u
#define COREDEBUG_DEMCR_OFFSET 0x0Cu
#define COREDEBUG_DEMCR_TRCENA_Pos 24u
#define COREDEBUG_DEMCR_TRCENA_Msk (0x1u << COREDEBUG_DEMCR_TRCENA_Pos)
#define COREDEBUG_DEMCR NSM_REG32(COREDEBUG_BASE + COREDEBUG_DEMCR_OFFSET)

#define FPU_BASE 0xE000EF30u
#define FPU_FPCCR_OFFSET 0x04u
#define FPU_FPCCR_LSPEN_Pos 30u
#define FPU_FPCCR_LSPEN_Msk (0x1u << FPU_FPCCR_LSPEN_Pos)
#define FPU_FPCCR_ASPEN_Pos 31u
#define FPU_FPCCR_ASPEN_Msk (0x1u << FPU_FPCCR_ASPEN_Pos)
#define FPU_FPCCR NSM_REG32(FPU_BASE + FPU_FPCCR_OFFSET)

/* System exception numbers (negative IRQn in CMSIS terms) are not needed:
 * SysTick's priority is set through SCB_SHPR3. */

/* ------------------------------------------------------ core intrinsics */
static inline void nsm_dmb(void) { __asm__ volatile("dmb" ::: "memory"); }
static inline void nsm_dsb(void) { __asm__ volatile("dsb" ::: "memory"); }
static inline void nsm_isb(void) { __asm__ volatile("isb" ::: "memory"); }
static inline void nsm_wfi(void) { __asm__ volatile("wfi" ::: "memory"); }
static inline void nsm_irq_disable(void) { __asm__ volatile("cpsid i" ::: "memory"); }
static inline void nsm_irq_enable(void) { __asm__ volatile("cpsie i" ::: "memory"); }
/** Read PRIMASK and mask interrupts; pass the result to nsm_irq_restore. */
static inline uint32_t nsm_irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask) : : "memory");
    return primask;
}
/** Restore PRIMASK saved by nsm_irq_save. */
static inline void nsm_irq_restore(uint32_t primask)
{
    __asm__ volatile("msr primask, %0" : : "r"(primask) : "memory");
}
/** Current main stack pointer. */
static inline uint32_t nsm_get_msp(void)
{
    uint32_t sp;
    __asm__ volatile("mrs %0, msp" : "=r"(sp));
    return sp;
}

#endif /* STM32F405_REGS_H */
