/*
 * Instruction-count benchmark image (tools/stm32/bench_tick.py).
 * The real application (firmware/core) over a HAL of plain arrays: the
 * harness running this image in unicorn writes the drives' frames into
 * bench_rx[], sets bench_time_us, calls bench_tick() (the control part) and
 * bench_housekeeping() (the rest of the tick) and reads bench_tx[].
 * No peripheral is touched, so the count is the core's tick alone.
 */
#include <stdint.h>

#include "nsm_app.h"
#include "nsm_err.h"
#include "nsm_hal.h"

#define BENCH_FRAMES 32u

nsm_can_frame bench_rx[BENCH_FRAMES];
volatile uint32_t bench_rx_count;
volatile uint32_t bench_rx_pos;
nsm_can_frame bench_tx[BENCH_FRAMES];
volatile uint32_t bench_tx_count;
volatile uint64_t bench_time_us;
volatile uint32_t bench_refreshes;
volatile int bench_fault_led;
volatile int bench_init_rc;
nsm_app bench_app;
static nsm_app_config s_cfg;

int nsm_hal_can_recv(nsm_can_frame *f)
{
    if (bench_rx_pos >= bench_rx_count) {
        return 0;
    }
    *f = bench_rx[bench_rx_pos];
    bench_rx_pos = bench_rx_pos + 1u;
    return 1;
}

int nsm_hal_can_send(const nsm_can_frame *f)
{
    if (bench_tx_count >= BENCH_FRAMES) {
        return NSM_ERR_FULL;
    }
    bench_tx[bench_tx_count] = *f;
    bench_tx_count = bench_tx_count + 1u;
    return NSM_OK;
}

void nsm_hal_can_health(nsm_can_health *h)
{
    h->tx_errors = 0u;
    h->rx_errors = 0u;
    h->bus_off = 0u;
    h->error_passive = 0u;
}

uint64_t nsm_hal_time_us(void) { return bench_time_us; }

void nsm_hal_fault_output(int on) { bench_fault_led = on; }

void nsm_hal_watchdog_refresh(void) { bench_refreshes = bench_refreshes + 1u; }

/** The control part of a tick, as the board's TIM2 interrupt runs it (the harness counts this call). */
void bench_tick(void) { nsm_app_tick_control(&bench_app); }

/** The tick's housekeeping, as the board's PendSV runs it after the control part (counted on its own). */
void bench_housekeeping(void) { nsm_app_tick_housekeeping(&bench_app); }

/* ---- the controller step alone, on a copy of the app's controller (the app is untouched) */
nsm_meas bench_meas;         /**< measurement of bench_ctrl_step (written by the harness or bench_ctrl_copy) */
nsm_traj_sample bench_ref;   /**< reference of bench_ctrl_step */
nsm_ctrl_out bench_out;      /**< its output */
volatile int bench_step_rc;  /**< its return code */
static nsm_ctrl s_ctrl;

/** Copy the app's controller; with from_app != 0 also its last measurement and reference. */
void bench_ctrl_copy(int from_app)
{
    s_ctrl = bench_app.ctrl;
    if (from_app) {
        for (uint8_t i = 0; i < 2u; i++) {
            const nsm_app_drive *d = nsm_app_get_drive(&bench_app, (uint8_t)(i + 1u));
            bench_meas.q_rad.v[i] = d->enc.pos_rad;
            bench_meas.qd_rad_s.v[i] = d->enc.vel_rad_s;
        }
        bench_ref = *nsm_app_last_reference(&bench_app);
    }
}

/** One nsm_ctrl_step of the copy at dt = 1 ms (the harness counts this call alone). */
void bench_ctrl_step(void) { bench_step_rc = nsm_ctrl_step(&s_ctrl, &bench_meas, &bench_ref, 1000u, &bench_out); }

/* ---- the SET_PARAM path check: nsm_app_reconfigure on a second app at rest (what the board runs in the tick that
 * receives a write), and for a refused path nsm_app_config_path_refusal (the reply's reason) after it */
static nsm_app s_app2;
static nsm_app_config s_pcfg;
volatile int bench_path_rc;  /**< nsm_app_reconfigure's return code */
volatile int bench_path_why; /**< nsm_path_reason of a refusal (0: accepted) */

/** Prepare case kind (not counted): 1 the paper's circle as a user circle, 2 a line (0.55, -0.05) -> (0.45, 0.08) m at
 * 0.2 m/s, 0.08 m/s^2 (accepted at k = 1), 3 the same p2p at 1 m/s, 0.4 m/s^2, 4 the line at 0.7 m/s^2 (refused:
 * ENVELOPE, after every point). */
void bench_path_setup(uint32_t kind)
{
    s_pcfg = s_cfg;
    s_pcfg.autostart = 0;
    (void)nsm_app_init(&s_app2, &s_pcfg);
    s_pcfg.user_path.type = kind == 1u ? (uint32_t)NSM_PATH_CIRCLE
                                       : (kind == 3u ? (uint32_t)NSM_PATH_P2P : (uint32_t)NSM_PATH_LINE);
    s_pcfg.user_path.a_m.v[0] = kind == 1u ? NSM_R(0.5) : NSM_R(0.55);
    s_pcfg.user_path.a_m.v[1] = kind == 1u ? 0 : NSM_R(-0.05);
    s_pcfg.user_path.b_m.v[0] = NSM_R(0.45);
    s_pcfg.user_path.b_m.v[1] = NSM_R(0.08);
    s_pcfg.user_path.radius_m = NSM_R(0.1);
    s_pcfg.user_path.period_us = 2500000u;
    s_pcfg.user_path.phase0_rad = 0;
    s_pcfg.user_path.dir = 1;
    s_pcfg.user_path.v_max_m_s = kind == 3u ? NSM_ONE : NSM_R(0.2);
    s_pcfg.user_path.a_max_m_s2 = kind == 3u ? NSM_R(0.4) : (kind == 4u ? NSM_R(0.7) : NSM_R(0.08));
    (void)nsm_app_path_reason(&s_pcfg, &s_pcfg.path);
}

static nsm_traj s_ptr;
static nsm_path_limits s_plim;
static nsm_path_scan s_scan;

/** Prepare the split check of case kind (bench_path_setup first; not counted): what the board's SET_PARAM does in
 * the request's tick (nsm_app_config_check_unscanned, nsm_path_scan_begin). */
void bench_path_scan_setup(void)
{
    nsm_path_reason why;
    (void)nsm_app_config_check_unscanned(&s_pcfg, &s_ptr, &s_plim, &why);
    nsm_path_scan_begin(&s_scan, &s_ptr, &s_plim);
}

/** One tick's share of the split check (NSM_BOARD_SCAN_POINTS points; the last one also finishes it): 1 when done. */
int bench_path_scan_step(void) { return nsm_path_scan_step(&s_scan, &s_ptr, &s_plim, NSM_BOARD_SCAN_POINTS); }

/** The board's last tick of an accepted check: the configuration applied (nsm_app_reconfigure_scanned). */
void bench_path_apply_scanned(void) { bench_path_rc = nsm_app_reconfigure_scanned(&s_app2, &s_pcfg, &s_ptr); }

/** The counted part: the reconfiguration, and the refusal's reason if it was refused. */
void bench_path_reconfigure(void)
{
    bench_path_rc = nsm_app_reconfigure(&s_app2, &s_pcfg);
    bench_path_why = bench_path_rc == NSM_OK ? 0 : (int)nsm_app_config_path_refusal(&s_pcfg);
}

/** Current state (DBC Ctrl_State value) and fault. */
int bench_state(void) { return (int)nsm_app_get_state(&bench_app); }
int bench_fault(void) { return (int)nsm_app_get_fault(&bench_app); }

/* ---- startup: the harness runs Reset_Handler up to its final bkpt. */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
void Reset_Handler(void);

typedef void (*bench_vector)(void);
typedef struct {
    uint32_t *sp;
    bench_vector reset;
} bench_vectors;

__attribute__((section(".isr_vector"), used)) const bench_vectors g_bench_vectors = {&_estack, Reset_Handler};

__attribute__((optimize("no-tree-loop-distribute-patterns"))) void Reset_Handler(void)
{
#if defined(__ARM_FP)
    /* CPACR: full access to CP10/CP11 (the FPU), as on the board. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
#endif
    const uint32_t *src = &_sidata;
    for (uintptr_t a = (uintptr_t)&_sdata; a < (uintptr_t)&_edata; a += 4u) {
        *(uint32_t *)a = *src++;
    }
    for (uintptr_t a = (uintptr_t)&_sbss; a < (uintptr_t)&_ebss; a += 4u) {
        *(uint32_t *)a = 0u;
    }
    nsm_app_default_config(&s_cfg);
    bench_init_rc = nsm_app_init(&bench_app, &s_cfg);
    for (;;) {
        __asm__ volatile("bkpt #0");
    }
}

/* No persistent store in the benchmark image (SAVE / LOAD answer NO_STORE). */
uint32_t nsm_hal_store_words(void) { return 0u; }

int nsm_hal_store_erase(uint32_t slot)
{
    (void)slot;
    return -1;
}

int nsm_hal_store_program(uint32_t slot, uint32_t word, uint32_t value)
{
    (void)slot;
    (void)word;
    (void)value;
    return -1;
}

int nsm_hal_store_read(uint32_t slot, uint32_t word, uint32_t *value)
{
    (void)slot;
    (void)word;
    (void)value;
    return -1;
}
