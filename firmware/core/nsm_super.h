/**
 * @file nsm_super.h
 * Supervision of the application: the drive checks of ENABLING and the controlled states
 * (heartbeat, axis error and state, the link's sample flags, feedback age, joint limits), the
 * readiness of a drive for enabling, the checks of a controller output (torque limits, workspace,
 * a tracking error that stays large) and the CAN error-passive timer. Each check returns the
 * fault to latch (nsm_err.h); latching and the reaction are nsm_app's.
 *
 * The struct is caller-allocated; nsm_super_init derives its squared thresholds from the
 * configuration. No HAL calls, no heap.
 */
#ifndef NSM_SUPER_H
#define NSM_SUPER_H

#include <stdint.h>

#include "nsm_app_config.h"
#include "nsm_ctrl.h"
#include "nsm_err.h"
#include "nsm_link.h"

/** Supervisor state (caller-allocated). */
typedef struct {
    nsm_real r2_min, r2_max;     /**< squared workspace radii, m^2 */
    nsm_real track_err2_max;     /**< track_err_max_m squared, m^2 */
    uint32_t track_err_age;      /**< consecutive steps with |X - X_d| above track_err_max_m */
    uint32_t error_passive_age;  /**< consecutive ticks in CAN error-passive */
} nsm_super;

/** Initialise from cfg (squared thresholds; ages 0). */
void nsm_super_init(nsm_super *s, const nsm_app_config *cfg);
/** 1 if drive d may be enabled: a heartbeat newer than the last command (hb_new), not older than
 *  heartbeat_timeout_ticks, no axis error, and an encoder sample not older than feedback_timeout_ticks. */
int nsm_super_drive_ready(const nsm_app_config *cfg, const nsm_link_drive *d);
/** The fault one drive d (index idx: 0, 1) must latch, first match in this order: HEARTBEAT_TIMEOUT,
 *  DRIVE_ERROR, DRIVE_LEFT_CLOSED_LOOP*, BAD_MEASUREMENT, OVERSPEED, JOINT_LIMIT* (late sample),
 *  FEEDBACK_STALE / FEEDBACK_TIMEOUT*, JOINT_LIMIT* (new sample); NSM_FAULT_NONE if none.
 *  The checks marked * apply only if controlled (APPROACH .. STOPPED, not ENABLING). */
nsm_fault nsm_super_drive_fault(const nsm_app_config *cfg, const nsm_link_drive *d, unsigned idx, int controlled);
/** nsm_super_drive_fault of drive 1, then drive 2: the first fault found, *idx = its drive index (0, 1;
 *  untouched if none); NSM_FAULT_NONE if none. */
nsm_fault nsm_super_drives_fault(const nsm_app_config *cfg, const nsm_link_drive drive[2], int controlled,
                                 unsigned *idx);
/** 1 if both torques are finite and within cfg->ctrl.tau_max_Nm, N*m. (static inline, like the
 *  other per-tick checks below: no LTO in the firmware build) */
static inline int nsm_super_torque_ok(const nsm_app_config *cfg, const nsm_vec2 *tau_Nm)
{
    unsigned i;
    for (i = 0; i < 2u; i++) {
        if (!nsm_is_finite(tau_Nm->v[i])) return 0;
        if (nsm_abs(tau_Nm->v[i]) > cfg->ctrl.tau_max_Nm[i]) return 0;
    }
    return 1;
}
/** Checks of a controller output after its torque: WORKSPACE_LIMIT (|X| outside [r_min_m, r_max_m]),
 *  else TRACKING_ERROR (|X - X_d| above track_err_max_m for more than track_err_ticks steps in a
 *  row; counts the steps, unless track_err_max_m is 0), else NSM_FAULT_NONE. */
nsm_fault nsm_super_output_fault(nsm_super *s, const nsm_app_config *cfg, const nsm_ctrl_out *out);
/** Restart the tracking-error count (a new approach). */
void nsm_super_track_restart(nsm_super *s);
/** One tick of the CAN error-passive timer: 1 once error_passive has been set for more than
 *  cfg->error_passive_ticks ticks in a row (the fault to latch: CAN_ERROR_PASSIVE). */
static inline int nsm_super_error_passive_expired(nsm_super *s, const nsm_app_config *cfg, int error_passive)
{
    /* static inline: runs in every tick (no LTO in the firmware build) */
    s->error_passive_age = !error_passive                       ? 0u
                         : s->error_passive_age == UINT32_MAX ? s->error_passive_age
                                                              : s->error_passive_age + 1u;
    return s->error_passive_age > cfg->error_passive_ticks;
}

#endif /* NSM_SUPER_H */
