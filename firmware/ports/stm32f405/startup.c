/*
 * Startup of the STM32F405 (Cortex-M4F): vector table, Reset_Handler and the
 * fault handlers. Written in C; the linker script is stm32f405.ld.
 */
#include <stdint.h>

#include "board.h"
#include "log.h"
#include "stm32f405_regs.h"

int main(void);

/* Linker script symbols (stm32f405.ld). */
extern uint32_t _sidata, _sdata, _edata;   /* .data: load address, start, end */
extern uint32_t _sbss, _ebss;              /* .bss in SRAM */
extern uint32_t _sccm_bss, _eccm_bss;      /* .ccm_bss in CCM (zeroed) */
extern uint32_t _sstack, _estack;          /* main stack, bottom of SRAM */

/** Pattern painted over the unused stack at reset (high-water mark). */
#define BOARD_STACK_PAINT 0xA5A5A5A5u

void Reset_Handler(void);
void NMI_Handler(void);
void HardFault_Handler(void);
void MemManage_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void TIM2_IRQHandler(void);
void PendSV_Handler(void);
void CAN1_RX0_IRQHandler(void);
void USART1_IRQHandler(void);
/* The PIL image's serial CAN link (can_pil.c); unused on the board: the default handler. */
void USART2_IRQHandler(void) __attribute__((weak, alias("Default_Handler")));
void board_fault_report(const uint32_t *frame, uint32_t kind);

/** Number of device interrupts of the STM32F405 (0..81, RM0090 table 61). */
#define BOARD_NUM_IRQ 82u

typedef void (*board_vector)(void);

/** The vector table: initial stack pointer, then exceptions 1..15 and IRQ 0..81. */
typedef struct {
    uint32_t *initial_sp;
    board_vector exceptions[15];
    board_vector irq[BOARD_NUM_IRQ];
} board_vector_table;

_Static_assert(sizeof(board_vector_table) == 4u * (1u + 15u + BOARD_NUM_IRQ), "vector table layout");

#define D Default_Handler
__attribute__((section(".isr_vector"), used)) const board_vector_table g_board_vectors = {
    &_estack,
    {
        Reset_Handler,      /* 1 */
        NMI_Handler,        /* 2 */
        HardFault_Handler,  /* 3 */
        MemManage_Handler,  /* 4 */
        BusFault_Handler,   /* 5 */
        UsageFault_Handler, /* 6 */
        0, 0, 0, 0,         /* 7..10 reserved */
        D,                  /* 11 SVCall */
        D,                  /* 12 DebugMonitor */
        0,                  /* 13 reserved */
        PendSV_Handler,     /* 14 PendSV: the tick's housekeeping (main.c) */
        SysTick_Handler,    /* 15 */
    },
    {
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D, /* 0..9 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,                   /* 10..19 (19 CAN1_TX) */
        CAN1_RX0_IRQHandler, /* 20 CAN1_RX0 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,               /* 21..27 */
        TIM2_IRQHandler, /* 28 TIM2 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,                 /* 29..36 */
        USART1_IRQHandler, /* 37 USART1 */
        USART2_IRQHandler, /* 38 USART2 (PIL image only) */
        D,                 /* 39 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D, /* 40..49 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D, /* 50..59 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D, /* 60..69 */
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D,
        D, /* 70..79 */
        D,
        D, /* 80..81 (81 FPU) */
    },
};
#undef D

_Static_assert(TIM2_IRQn == 28u && CAN1_RX0_IRQn == 20u && USART1_IRQn == 37u && USART2_IRQn == 38u,
               "the vector table above places these handlers by number");

/* No library code may run before .data/.bss exist, so the copy loops are
 * written out and kept from being turned into memcpy/memset calls. */
__attribute__((optimize("no-tree-loop-distribute-patterns"))) void Reset_Handler(void)
{
#if defined(__ARM_FP)
    /* Full access to CP10/CP11 before any floating-point instruction runs. */
    SCB_CPACR |= SCB_CPACR_CP10_Msk | SCB_CPACR_CP11_Msk;
    nsm_dsb();
    nsm_isb();
    /* Automatic and lazy FP context stacking (the reset default, made explicit):
     * an interrupt that uses the FPU preserves the interrupted FP registers. */
    FPU_FPCCR |= FPU_FPCCR_ASPEN_Msk | FPU_FPCCR_LSPEN_Msk;
#endif
    /* Bounds as addresses: the linker symbols are distinct objects to C. */
    const uint32_t *src = &_sidata;
    for (uintptr_t a = (uintptr_t)&_sdata; a < (uintptr_t)&_edata; a += 4u) {
        *(uint32_t *)a = *src++;
    }
    for (uintptr_t a = (uintptr_t)&_sbss; a < (uintptr_t)&_ebss; a += 4u) {
        *(uint32_t *)a = 0u;
    }
    for (uintptr_t a = (uintptr_t)&_sccm_bss; a < (uintptr_t)&_eccm_bss; a += 4u) {
        *(uint32_t *)a = 0u;
    }
    /* Paint the stack below the current frame (keep 64 bytes of margin). */
    {
        volatile uint32_t *p = &_sstack;
        uint32_t limit = nsm_get_msp() - 64u;
        while ((uint32_t)(uintptr_t)p < limit) {
            *p++ = BOARD_STACK_PAINT;
        }
    }
    SCB_VTOR = (uint32_t)(uintptr_t)&g_board_vectors;
    nsm_dsb();
    (void)main();
    board_fatal("main returned", 0u);
}

/** Deepest stack use so far, bytes (from the paint pattern). */
uint32_t board_stack_high_water(void)
{
    uintptr_t a = (uintptr_t)&_sstack;
    while (a < (uintptr_t)&_estack && *(const uint32_t *)a == BOARD_STACK_PAINT) {
        a += 4u;
    }
    return (uint32_t)((uintptr_t)&_estack - a);
}

/** Size of the main stack reserved by the linker script, bytes. */
uint32_t board_stack_size(void)
{
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)&_sstack);
}

/* Fault handlers pass the stacked exception frame (r0-r3, r12, lr, pc, xpsr)
 * so the report can name the faulting instruction. */
#define BOARD_FAULT_TRAMPOLINE(name, kind)                                   \
    __attribute__((naked)) void name(void)                                   \
    {                                                                        \
        __asm__ volatile("tst lr, #4\n\t"                                    \
                         "ite eq\n\t"                                        \
                         "mrseq r0, msp\n\t"                                 \
                         "mrsne r0, psp\n\t"                                 \
                         "movs r1, #" #kind "\n\t"                           \
                         "b board_fault_report\n\t");                        \
    }

BOARD_FAULT_TRAMPOLINE(HardFault_Handler, 3)
BOARD_FAULT_TRAMPOLINE(MemManage_Handler, 4)
BOARD_FAULT_TRAMPOLINE(BusFault_Handler, 5)
BOARD_FAULT_TRAMPOLINE(UsageFault_Handler, 6)

void board_fault_report(const uint32_t *frame, uint32_t kind)
{
    static const char *const names[] = {"?", "?", "?", "hardfault", "memmanage", "busfault", "usagefault"};
    board_log_str("FATAL ");
    board_log_str(names[kind < 7u ? kind : 0u]);
    board_log_str(" pc=");
    board_log_hex(frame[6]);
    board_log_str(" lr=");
    board_log_hex(frame[5]);
    board_log_str(" cfsr=");
    board_log_hex(SCB_CFSR);
    board_log_str(" hfsr=");
    board_log_hex(SCB_HFSR);
    board_log_str("\r\n");
    board_fatal("fault", kind);
}

void NMI_Handler(void)
{
    /* The only NMI source here is the clock security system: HSE failed and
     * the hardware switched SYSCLK to HSI. Every rate (tick, CAN) is wrong now. */
    RCC_CIR = RCC_CIR_CSSC_Msk;
    board_fatal("clock security: HSE lost", RCC_CR);
}

void Default_Handler(void)
{
    uint32_t ipsr;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    board_fatal("unexpected exception", ipsr);
}
