/*
 * Boot and the control tick of the STM32F405 board: clocks, time base, log,
 * CAN, application, IWDG, then TIM2 at NSM_STM32_TICK_HZ. TIM2_IRQHandler is
 * a trampoline into nsm_app_tick_control (the torque path) and pends PendSV,
 * whose handler runs the tick's nsm_app_tick_housekeeping at a lower priority
 * (docs/ports.md, "Time base and the tick"); the main loop only prints the
 * status line and sleeps.
 */
#include <stdint.h>

#include "board.h"
#include "board_config.h"
#include "can.h"
#include "clock.h"
#include "log.h"
#include "nsm_app.h"
#include "nsm_hal.h"
#include "nsm_scalar.h"
#include "stm32f405_regs.h"

#ifndef NSM_STM32_BUILD_ID
#define NSM_STM32_BUILD_ID "dev"
#endif

_Static_assert(NSM_STM32_TIM_COUNT_HZ % NSM_STM32_TICK_HZ == 0u, "whole number of counts per tick");
_Static_assert(NSM_STM32_TIM_COUNT_HZ / NSM_STM32_TICK_HZ <= 0x10000u, "tick period fits 16 bits");

static nsm_app s_app;
static nsm_app_config s_cfg;
static board_clocks s_clk;
static board_can_status s_can;
static int s_app_rc;

static volatile uint32_t s_ticks;
static volatile uint32_t s_overruns;
static volatile uint32_t s_tick_max_us;
static volatile uint32_t s_tick_last_us;
static volatile int s_in_tick;
static volatile int s_housekeeping_due; /* 1 from a control part's end until its housekeeping has run */
static volatile int s_tick_deferred;    /* a tick came while the housekeeping ran: run it after (late) */
static volatile uint32_t s_hk_max_us;   /* longest housekeeping, us */
static uint32_t s_cycles_per_us;
static int s_tick_from_systick; /* 1: fallback, SysTick pends TIM2's interrupt */
static uint32_t s_tim2_check_updates;

static int tick_pending(void)
{
    return (TIM2_SR & TIM2_SR_UIF_Msk) != 0u || (NVIC_ISPR(TIM2_IRQn) & NVIC_BIT(TIM2_IRQn)) != 0u;
}

void TIM2_IRQHandler(void)
{
    uint64_t c0 = board_cycles();
    /* Acknowledge first (rc_w0: writing 0 clears UIF only), read back so the
     * clear has reached the timer, then drop a pending state the NVIC may
     * have latched before the clear: a pending bit at the end is then a new
     * period. */
    TIM2_SR = ~TIM2_SR_UIF_Msk;
    (void)TIM2_SR;
    NVIC_ICPR(TIM2_IRQn) = NVIC_BIT(TIM2_IRQn);
    if (s_in_tick) {
        /* Re-entered while a tick runs (only possible if priorities are changed). */
        s_overruns = s_overruns + 1u;
        nsm_app_report_overrun(&s_app);
        return;
    }
    if (s_housekeeping_due) {
        /* The last tick's housekeeping (PendSV, preempted here) has not finished: never run a control part over
         * it. The tick runs when it has, late (PendSV_Handler pends it); an overrun unless a SAVE's flash erase
         * stalled the housekeeping (drives IDLE: the missed periods are no overrun). */
        if (!board_store_stalled_peek()) {
            s_overruns = s_overruns + 1u;
            nsm_app_report_overrun(&s_app);
            s_tick_deferred = 1;
        }
        return;
    }
    s_in_tick = 1;
    s_ticks = s_ticks + 1u;
    board_can_tick_begin();
    nsm_app_tick_control(&s_app);
    s_in_tick = 0;
    s_housekeeping_due = 1;
    SCB_ICSR = SCB_ICSR_PENDSVSET_Msk; /* the housekeeping runs once this handler returns */
    if (tick_pending()) {
        /* The next period began while the tick ran: an overrun. The pending
         * update runs the next tick late rather than dropping it. */
        s_overruns = s_overruns + 1u;
        nsm_app_report_overrun(&s_app);
    }
    uint32_t cost = (uint32_t)((board_cycles() - c0) / s_cycles_per_us);
    s_tick_last_us = cost;
    if (cost > s_tick_max_us) {
        s_tick_max_us = cost;
    }
}

/** The housekeeping of the tick the control part just ran (board protocol, status and telemetry, the next
 *  reference, watchdog), below the tick's priority: the next control part only ever follows it. */
void PendSV_Handler(void)
{
    uint64_t c0 = board_cycles();
    nsm_app_tick_housekeeping(&s_app);
    s_housekeeping_due = 0;
    if (board_store_stalled_take()) {
        /* A SAVE's flash erase stalled the housekeeping (only with the drives IDLE): the periods it missed are
         * no overrun; the next tick starts on the next period. */
        s_tick_deferred = 0;
        TIM2_SR = ~TIM2_SR_UIF_Msk;
        (void)TIM2_SR;
        NVIC_ICPR(TIM2_IRQn) = NVIC_BIT(TIM2_IRQn);
    } else if (s_tick_deferred) {
        s_tick_deferred = 0;
        NVIC_ISPR(TIM2_IRQn) = NVIC_BIT(TIM2_IRQn); /* the tick that came meanwhile, now */
    }
    uint32_t cost = (uint32_t)((board_cycles() - c0) / s_cycles_per_us);
    if (cost > s_hk_max_us) {
        s_hk_max_us = cost;
    }
}

static void tim2_program(uint32_t tim_hz)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN_Msk;
    (void)RCC_APB1ENR;
    TIM2_CR1 = TIM2_CR1_URS_Msk; /* only counter overflow raises UIF, not UG */
    TIM2_DIER = 0u;
    TIM2_PSC = (tim_hz + NSM_STM32_TIM_COUNT_HZ / 2u) / NSM_STM32_TIM_COUNT_HZ - 1u;
    TIM2_ARR = NSM_STM32_TIM_COUNT_HZ / NSM_STM32_TICK_HZ - 1u;
    TIM2_EGR = TIM2_EGR_UG_Msk; /* the prescaler is buffered: load it now */
    TIM2_CNT = 0u;
    TIM2_SR = 0u;
    TIM2_DIER = TIM2_DIER_UIE_Msk;
    TIM2_CR1 = TIM2_CR1_URS_Msk | TIM2_CR1_CEN_Msk;
}

/** Count TIM2 updates (polled, interrupt not yet enabled) over 10 periods of
 *  the core clock; a working timer gives 10 (9..11 with the phase). */
static uint32_t tim2_check(void)
{
    uint32_t n = 0u;
    uint64_t c0 = board_cycles();
    uint64_t span = (uint64_t)board_hclk_hz() / NSM_STM32_TICK_HZ * 10u;
    while (board_cycles() - c0 < span) {
        if (TIM2_SR & TIM2_SR_UIF_Msk) {
            TIM2_SR = ~TIM2_SR_UIF_Msk;
            n++;
        }
    }
    return n;
}

/** Program TIM2 and check its period (before the IWDG runs: the check takes 10 ms). */
static void tick_prepare(uint32_t tim_hz)
{
    tim2_program(tim_hz);
    s_tim2_check_updates = tim2_check();
    NVIC_IPR_BYTE(TIM2_IRQn) = (uint8_t)(NSM_STM32_PRIO_TICK << (8u - NVIC_PRIO_BITS));
    /* TIM2 that does not keep its period (QEMU 7.2's model re-arms it late)
     * is replaced by SysTick, which the emulator models exactly, pending the
     * same interrupt at the tick rate: the handler is the same trampoline. */
    s_tick_from_systick = s_tim2_check_updates < 9u || s_tim2_check_updates > 11u;
    if (s_tick_from_systick) {
        TIM2_CR1 = 0u;
        TIM2_DIER = 0u;
    }
}

static void tick_enable(void)
{
    TIM2_SR = 0u;
    NVIC_ICPR(TIM2_IRQn) = NVIC_BIT(TIM2_IRQn);
    NVIC_ISER(TIM2_IRQn) = NVIC_BIT(TIM2_IRQn);
    if (s_tick_from_systick) {
        board_time_drive_tick(NSM_STM32_TICK_HZ, TIM2_IRQn);
    }
}

static const char *clk_name(board_clk_source s)
{
    switch (s) {
    case BOARD_CLK_PLL_HSE: return "pll-hse";
    case BOARD_CLK_PLL_HSI: return "pll-hsi (HSE did not start)";
    case BOARD_CLK_HSI: return "hsi (PLL did not lock)";
    case BOARD_CLK_EMULATED: return "emulated (RCC not answering, nominal clocks assumed)";
    default: return "?";
    }
}

static void log_kv(const char *key, uint32_t v)
{
    board_log_str(" ");
    board_log_str(key);
    board_log_str("=");
    board_log_u32(v);
}

static void log_reset_cause(uint32_t f)
{
    board_log_str("reset:");
    if (f & RCC_CSR_WDGRSTF_Msk) board_log_str(" iwdg");
    if (f & RCC_CSR_WWDGRSTF_Msk) board_log_str(" wwdg");
    if (f & RCC_CSR_SFTRSTF_Msk) board_log_str(" software");
    if (f & RCC_CSR_PORRSTF_Msk) board_log_str(" power-on");
    if (f & RCC_CSR_BORRSTF_Msk) board_log_str(" brown-out");
    if (f & RCC_CSR_PADRSTF_Msk) board_log_str(" pin");
    if (f & RCC_CSR_LPWRRSTF_Msk) board_log_str(" low-power");
    if (f == 0u) board_log_str(" unknown");
    board_log_str("\r\n");
}

static void banner(uint32_t tim_hz)
{
    board_log_str("\r\nnsmc-arm stm32f405 board " NSM_STM32_BUILD_ID " variant=" NSM_VARIANT_NAME "\r\n");
    log_reset_cause(s_clk.reset_flags);
    board_log_str("clock: ");
    board_log_str(clk_name(s_clk.source));
    log_kv("sysclk_hz", s_clk.sysclk_hz);
    log_kv("hclk_hz", s_clk.hclk_hz);
    log_kv("pclk1_hz", s_clk.pclk1_hz);
    log_kv("pclk2_hz", s_clk.pclk2_hz);
    log_kv("flash_ws", s_clk.flash_latency);
    board_log_str("\r\n");
    board_log_str("tim2:");
    log_kv("expected_hz", s_clk.tim_apb1_hz);
    log_kv("measured_hz", s_clk.tim_measured_hz);
    log_kv("used_hz", tim_hz);
    log_kv("tick_hz", NSM_STM32_TICK_HZ);
    board_log_str("\r\n");
}

static void status_line(void)
{
    nsm_can_health h;
    const board_can_stats *cs = board_can_get_stats();
    nsm_hal_can_health(&h);
    board_log_str("status");
    log_kv("t_ms", (uint32_t)(nsm_hal_time_us() / 1000u));
    log_kv("ticks", s_ticks);
    board_log_str(s_tick_from_systick ? " tick_src=systick" : " tick_src=tim2");
    nsm_app_state st = nsm_app_get_state(&s_app);
    nsm_vec2 tau = nsm_app_torque_cmd(&s_app);
    const nsm_app_counters *ac = nsm_app_get_counters(&s_app);
    board_log_str(" state=");
    board_log_str(nsm_app_state_name(st));
    board_log_str(" state_code=");
    board_log_i32((int32_t)st);
    board_log_str(" fault=");
    board_log_i32((int32_t)nsm_app_get_fault(&s_app));
    board_log_str(" tau_mNm=");
    board_log_i32(nsm_to_scaled_int(tau.v[0], NSM_R(1000), -1000000000, 1000000000));
    board_log_str(",");
    board_log_i32(nsm_to_scaled_int(tau.v[1], NSM_R(1000), -1000000000, 1000000000));
    log_kv("app_ticks", ac->ticks);
    log_kv("app_tick_max_us", ac->tick_time_max_us);
    log_kv("app_tx_failed", ac->tx_failed);
    log_kv("overruns", s_overruns);
    log_kv("wdg", board_watchdog_refreshes());
    log_kv("tick_us", s_tick_last_us);
    log_kv("tick_max_us", s_tick_max_us);
    log_kv("hk_max_us", s_hk_max_us);
    board_log_str(" can=");
    board_log_str(board_can_status_name(s_can));
    log_kv("rx", cs->rx_frames);
    log_kv("rx_drop", cs->rx_ring_drops + cs->rx_fifo_overruns);
    log_kv("tx", cs->tx_frames);
    log_kv("tx_full", cs->tx_full);
    log_kv("tx_abort", cs->tx_aborts);
    log_kv("tq_frames", cs->torque_frames);
    log_kv("tq_nonzero", cs->torque_nonzero);
    log_kv("tec", h.tx_errors);
    log_kv("rec", h.rx_errors);
    log_kv("boff", h.bus_off);
    log_kv("stack", board_stack_high_water());
    log_kv("log_drop", board_log_dropped());
    board_log_str("\r\n");
}

int main(void)
{
    /* All priority bits preempt (PRIGROUP 3 leaves no subpriority on 4 bits). */
    SCB_AIRCR = (SCB_AIRCR_VECTKEY << SCB_AIRCR_VECTKEY_Pos) | (3u << SCB_AIRCR_PRIGROUP_Pos);
    SCB_SHCSR |= SCB_SHCSR_MEMFAULTENA_Msk | SCB_SHCSR_BUSFAULTENA_Msk | SCB_SHCSR_USGFAULTENA_Msk;
    SCB_CCR |= SCB_CCR_DIV_0_TRP_Msk;

    board_clock_init(&s_clk);
    board_time_init(s_clk.hclk_hz);
    board_led_init();
    board_log_init(s_clk.pclk2_hz);

    /* TIM2's clock follows from the RCC settings; it is also measured against
     * the core clock. Silicon uses the computed value (the measurement is a
     * check in the banner); without an RCC (emulator) the measurement is all
     * there is, rounded to whole MHz. */
    s_clk.tim_measured_hz = board_measure_tim2_hz();
    uint32_t tim_hz = s_clk.tim_apb1_hz;
    if (s_clk.source == BOARD_CLK_EMULATED && s_clk.tim_measured_hz >= NSM_STM32_TIM_COUNT_HZ) {
        tim_hz = (s_clk.tim_measured_hz + 500000u) / 1000000u * 1000000u;
    }
    banner(tim_hz);

    /* CAN only from the crystal: the HSI (+-1 % at 25 C, more over temperature) is outside the bus's
     * oscillator tolerance (+-0.556 %, docs/ports.md). Without it bxCAN is never started (it stays in
     * its reset state, sleep mode, off the bus): no frame, so no torque; the app latches HSE_NOT_READY
     * (LED, status line). The emulator has no RCC: its clocks are taken as nominal. */
    int can_allowed = s_clk.source == BOARD_CLK_PLL_HSE || s_clk.source == BOARD_CLK_EMULATED;
    s_can = can_allowed ? board_can_init(s_clk.pclk1_hz) : BOARD_CAN_NO_HSE;
    board_log_str("can: ");
    board_log_str(board_can_status_name(s_can));
    board_log_str(" btr=");
    board_log_hex(board_can_get_stats()->btr);
    board_log_str("\r\n");

    nsm_app_default_config(&s_cfg);
    /* the saved configuration (flash sectors 10, 11) over the defaults; a lost one latches CONFIG_LOST */
    s_app_rc = nsm_board_boot(&s_app, &s_cfg);
    if (!can_allowed) {
        nsm_app_report_port_fault(&s_app, NSM_FAULT_HSE_NOT_READY);
    }
    board_log_str("app: init rc=");
    board_log_i32(s_app_rc);
    board_log_str(" config_store=");
    board_log_i32((int32_t)s_app.board.store.status);
    log_kv("config_seq", s_app.board.store.seq);
    board_log_str("\r\n");
    /* A rejected configuration still runs the tick: the core reports its
     * fault on CAN and keeps the drives disabled. */

    s_cycles_per_us = board_hclk_hz() / 1000000u;
    SCB_SHPR3 = (SCB_SHPR3 & ~SCB_SHPR3_PRI_14_Msk) |
                ((NSM_STM32_PRIO_HOUSEKEEPING << (8u - NVIC_PRIO_BITS)) << SCB_SHPR3_PRI_14_Pos);
    tick_prepare(tim_hz);
    /* From here on only completed ticks (nsm_hal_watchdog_refresh) keep the board alive. */
    board_watchdog_start();
    tick_enable();
    board_log_str("tick: source=");
    board_log_str(s_tick_from_systick ? "systick (TIM2 failed its period check)" : "tim2");
    log_kv("tim2_updates_in_10_periods", s_tim2_check_updates);
    board_log_str("\r\nwatchdog: started");
    log_kv("iwdg_reload", NSM_STM32_IWDG_RELOAD);
    log_kv("iwdg_prescaler_code", NSM_STM32_IWDG_PR);
    log_kv("stack_size", board_stack_size());
    board_log_str("\r\n");

    uint32_t next = NSM_STM32_STATUS_TICKS;
    for (;;) {
        if ((int32_t)(s_ticks - next) >= 0) {
            next += NSM_STM32_STATUS_TICKS;
            status_line();
        }
        nsm_wfi();
    }
}
