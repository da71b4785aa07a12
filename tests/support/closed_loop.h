/**
 * @file closed_loop.h
 * Test support: runs a firmware controller (nsm_ctrl) against the analytic
 * arm model (arm_model.h) at 1 kHz on the paper's circle and measures the
 * tracking metrics. Used by the closed-loop Unity tests and by the tuning
 * benchmark.
 */
#ifndef CLOSED_LOOP_H
#define CLOSED_LOOP_H

#include "arm_model.h"
#include "nsm_ctrl.h"
#include "ref_ctrl.h"

/** One closed-loop experiment. */
typedef struct {
    nsm_ctrl_config cfg;    /**< controller configuration (geom_est carries the uncertainty) */
    arm_params arm;         /**< the true plant */
    double offset_m[2];     /**< start point = circle start + offset, at rest */
    double duration_s;      /**< run length */
    double metric_from_s;   /**< RMS/max are taken over t >= this */
    unsigned long cpr;      /**< encoder counts per turn, 0 = ideal measurement */
    double pll_bw_rad_s;    /**< drive velocity estimate: ODrive-style PLL bandwidth (8 kHz), 0 = exact velocity
                                 (with cpr > 0 and no PLL: backward difference of the counts) */
    int delay_ticks;        /**< torque computed from the sample at t acts over [t + delay, t + delay + 1 ms]
                                 (1 = the CAN loop: encoder frame in, torque frame out, applied next ms) */
    int use_reference;      /**< 1: run the double-precision reference (ref_ctrl.h) instead of nsm_ctrl (NSMC law only) */
} cl_scenario;

/** Metrics of one run. */
typedef struct {
    double rms_all_m;       /**< RMS Cartesian error over the whole run */
    double rms_after_m;     /**< RMS Cartesian error for t >= metric_from_s */
    double max_after_m;     /**< maximum Cartesian error for t >= metric_from_s */
    double tv_Nm_s[2];      /**< torque total variation per second, per joint */
    double peak_tau_Nm[2];  /**< peak |torque| per joint */
    int ctrl_errors;        /**< steps where nsm_ctrl_step returned an error */
    int saturated_steps;    /**< steps with a saturated torque */
} cl_result;

/** Default scenario: Table 1 arm, horizontal, 5 cm radial offset, 5 s, metrics from 1 s, ideal sensors, no delay. */
void cl_default(cl_scenario *s, nsm_preset preset);
/** Scale the estimated link lengths by k (0.1 and 1.9 are the paper's 90% cases). */
void cl_set_uncertainty(cl_scenario *s, double k);
/** The CAN loop as the SIL sees it: 2^16 counts per turn, PLL 1000 rad/s, 1 tick of delay. */
void cl_set_realistic(cl_scenario *s);
/** The double-precision reference's configuration for cfg (NSMC law). */
ref_cfg cl_ref_cfg(const nsm_ctrl_config *cfg);
/** Run the experiment; returns 0, or -1 if the configuration is rejected or the start point unreachable. */
int cl_run(const cl_scenario *s, cl_result *r);

#endif /* CLOSED_LOOP_H */
