/**
 * @file nsm_loopmon.h
 * Loop-health monitor of the closed-loop states (nsm_app.c monitor_step: the approach's move, HOLD, TRACKING,
 * STOPPED, with the thresholds of each; docs/design.md): catches a loop that stays inside every static limit
 * but no longer tracks as it should, within about half a second:
 *
 * - torque saturation duty: the share of ticks with a joint torque within 2 % of its limit,
 *   low-pass filtered (time constant tau_s); above sat_duty_max -> TORQUE_SATURATION;
 * - oscillation energy: the mean square (same filter) of each joint torque high-passed at
 *   osc_hp_hz (a first-order filter; the path itself lives below 2 Hz, a limit cycle of the sampled
 *   loop at tens of Hz); its RMS above osc_max_frac x the joint's torque limit -> OSCILLATION;
 * - divergence after convergence: the filtered RMS of the error (the larger of its x and y
 *   components) above max(div_floor_m, div_ratio x the smallest filtered RMS reached since tracking
 *   started) -> TRACKING_DIVERGED (compared as mean squares: no square root in the tick).
 *
 * Each check arms settle_ticks after the tracking start (the reaching transient is the reference
 * generator's job) and is off when its threshold is 0. All arithmetic is nsm_real, so the float and
 * fixed builds run the same monitor: the error's square is kept in mm^2 and the torques' squares in
 * (N*m)^2 (Q15.16 holds both; in the fixed build the error's square saturates at (181 mm)^2, above every
 * threshold). Caller-allocated, no HAL calls, no heap.
 */
#ifndef NSM_LOOPMON_H
#define NSM_LOOPMON_H

#include <stdint.h>

#include "nsm_err.h"
#include "nsm_kin.h"
#include "nsm_scalar.h"

/** Thresholds of the monitor (part of the application configuration). */
typedef struct {
    uint32_t settle_ticks; /**< ticks of tracking before the checks arm (0: at once) */
    nsm_real tau_s;        /**< time constant of the duty, energy and error filters, s (> 0) */
    nsm_real sat_duty_max; /**< largest filtered saturation duty, 0..1 (0: check off) */
    nsm_real osc_hp_hz;    /**< corner of the torque high-pass, Hz (> 0) */
    nsm_real osc_max_frac; /**< largest high-band torque RMS / torque limit, per joint (0: off) */
    nsm_real div_ratio;    /**< largest filtered error / smallest filtered error so far (0: off) */
    nsm_real div_floor_m;  /**< the divergence threshold is never below this, m */
} nsm_loopmon_config;

/** Monitor state (caller-allocated). */
typedef struct {
    nsm_real a;             /**< filter coefficient dt / tau_s */
    nsm_real hp_c;          /**< high-pass coefficient RC / (RC + dt) */
    nsm_real osc_ms_max[2]; /**< (osc_max_frac x tau_max_j)^2, (N*m)^2 */
    nsm_real sat_Nm[2];     /**< 98 % of tau_max_j: a torque at or above it counts as saturated, N*m */
    nsm_real floor_ms;      /**< div_floor_m^2 in mm^2 */
    nsm_real ratio2;        /**< div_ratio^2 */
    nsm_real duty;          /**< filtered saturation duty, 0..1 */
    nsm_real hp[2];         /**< high-passed torque, N*m */
    nsm_real tau_prev[2];   /**< last torque, N*m */
    nsm_real ms[2];         /**< filtered square of the high-passed torque, (N*m)^2 */
    nsm_real err_ms;        /**< filtered |X - X_d|^2, mm^2 */
    nsm_real err_min_ms;    /**< smallest err_ms since the tracking start (after settle), mm^2 */
    uint32_t ticks;         /**< ticks since the tracking start (saturates) */
} nsm_loopmon;

/** Check a configuration: 1 if every value is in range (tau_s, osc_hp_hz > 0; fractions >= 0). */
int nsm_loopmon_config_ok(const nsm_loopmon_config *c);
/** Set up from the configuration, the tick period dt_s (s) and the torque limits (N*m); then restart. */
void nsm_loopmon_init(nsm_loopmon *m, const nsm_loopmon_config *c, nsm_real dt_s, const nsm_real tau_max_Nm[2]);
/** A new tracking start: filters and counts back to zero (thresholds kept). */
void nsm_loopmon_restart(nsm_loopmon *m);
/** One tracking tick with the commanded (saturated) torque tau_Nm (against the limits given to init) and
 *  the error dx_m = X - X_d, m. Returns the fault to latch (TORQUE_SATURATION, OSCILLATION,
 *  TRACKING_DIVERGED, first in this order) or NSM_FAULT_NONE. */
nsm_fault nsm_loopmon_step(nsm_loopmon *m, const nsm_loopmon_config *c, const nsm_vec2 *tau_Nm, const nsm_vec2 *dx_m);

#endif /* NSM_LOOPMON_H */
