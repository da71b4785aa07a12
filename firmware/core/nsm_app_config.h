/**
 * @file nsm_app_config.h
 * Configuration of the firmware application (nsm_app): the fields with their units and defaults,
 * the defaults, and the validity check nsm_app_init applies. No HAL calls, no state.
 */
#ifndef NSM_APP_CONFIG_H
#define NSM_APP_CONFIG_H

#include <stdint.h>

#include "nsm_ctrl.h"
#include "nsm_loopmon.h"
#include "nsm_path.h"
#include "nsm_scalar.h"
#include "nsm_traj.h"

/** Configuration. nsm_app_default_config() gives the defaults noted per field. */
typedef struct {
    nsm_ctrl_config ctrl;            /**< control law and gains (default: NSM_PRESET_TUNED) */
    uint32_t preset;                 /**< the gain preset (nsm_preset) last loaded into ctrl, as the parameter
                                          "preset" reports it (default NSM_PRESET_TUNED); gains set since keep it */
    nsm_traj path;                   /**< tracking path (default: nsm_traj_paper_circle) */
    nsm_path user_path;              /**< user path (nsm_path.h; default type DEFAULT: path above as is); any other
                                          type replaces path at nsm_app_init, after nsm_app_path_reason accepts it */
    nsm_vec2 start_offset_m;         /**< approach target = path start + this offset, m (default 0, 0) */
    uint32_t approach_us;            /**< approach move duration, us (> 0; default 2 s) */
    uint32_t hold_us;                /**< hold before tracking, us (default 0.5 s; 0 = none) */
    uint32_t laps;                   /**< path periods to track before STOPPED; 0 = forever (default) */
    int reset_weights_at_tracking;   /**< 0: nsm_ctrl_restart at tracking start, keep the weights learned in
                                          the approach (default; W(0) = 0 at the approach start, where every
                                          run and every recovery begins); 1: nsm_ctrl_reset there (W = 0) */
    uint32_t tick_us;                /**< tick period = controller dt, us (default 1000) */
    uint32_t heartbeat_timeout_ticks; /**< heartbeat older than this faults while enabled (default 50) */
    uint32_t feedback_timeout_ticks; /**< encoder sample older than this faults while active (default 3) */
    uint32_t feedback_hold_ticks;    /**< sample age up to which the previous torque is re-sent (default 1,
                                          must be < feedback_timeout_ticks; older: zero torque) */
    uint32_t enable_timeout_ticks;   /**< closed loop not reached within this faults (default 500) */
    uint32_t error_passive_ticks;    /**< CAN error-passive for longer than this faults (default 100) */
    nsm_real max_jump_rad;           /**< plausibility: |dq - qd dt| between consecutive samples above this is a
                                          BAD_MEASUREMENT (default 0.002 rad; the path needs < 1e-5) */
    nsm_real qd_max_rad_s;           /**< speed limit: a joint speed above this is an OVERSPEED fault
                                          (default 10 rad/s; the path needs < 1, the approach < 2) */
    nsm_real track_err_max_m;        /**< supervisor: |X - X_d| above this for more than track_err_ticks
                                          ticks in a row latches TRACKING_ERROR (default 0.15 m; 0 = off;
                                          the tracking starts start_offset_m, 5 cm, off the path) */
    uint32_t track_err_ticks;        /**< (default 200 = 0.2 s) */
    nsm_real max_dqd_rad_s;          /**< plausibility: |qd - qd_prev| between consecutive samples above this
                                          is a BAD_MEASUREMENT (default 1 rad/s per tick = 1000 rad/s^2; the
                                          torque limits can give the Table 1 arm at most ~600 rad/s^2) */
    nsm_real vel_est_bw_rad_s;       /**< bandwidth of the drives' velocity estimate (their PLL), rad/s: the order
                                          check allows for its lag, 2 / (bandwidth x tick) ticks (default 300: the slowest
                                          estimate of the envelope; a faster one only makes the check stricter
                                          than it needs to be) */
    uint32_t status_period_ticks;    /**< Board_Status period (default 10) */
    uint32_t tx_frames_per_tick;     /**< most frames handed to the HAL per tick (default 3: bxCAN's TX
                                          mailboxes); torque first, then commands, then board frames */
    uint32_t telemetry_period_ticks; /**< Board_Telemetry period (default 10: the 60 % bus budget, docs/protocol.md) */
    nsm_real q_min_rad[2];           /**< joint limits, rad (default q1 +-3.1, q2 +-3.0) */
    nsm_real q_max_rad[2];
    nsm_real r_min_m;                /**< workspace: |X| of the end effector in [r_min, r_max], m */
    nsm_real r_max_m;                /**< (default 0.2 .. 0.82; the arm reaches 0.15 .. 0.85) */
    int autostart;                   /**< 1: enable the drives and run as soon as both are ready (default, the
                                          SIL and demo behaviour); 0: wait in WAIT_DRIVES for a start request
                                          (nsm_app_start, the board protocol's START) */
    uint8_t board_node;              /**< CAN Simple node of the board's own frames (0x10: ids 0x200..0x21F);
                                          fixed in this build, NSM_PROTO_BOARD_NODE; a drive's node (1, 2) is refused */
    nsm_loopmon_config mon;          /**< loop-health monitor while TRACKING (nsm_loopmon.h; default: arms after
                                          1 s, filters 0.2 s, saturation duty 0.25, 20 Hz band at 25 % of the
                                          torque limit, divergence 20x the converged error and >= 2 mm) */
} nsm_app_config;

/** Fill cfg with the defaults (see nsm_app_config); a NULL cfg is ignored. */
void nsm_app_default_config(nsm_app_config *cfg);
/** Check cfg (timeouts, periods, budget, limits, path; not the controller gains, see nsm_ctrl_config_check):
 *  NSM_OK, NSM_ERR_ARG (NULL) or NSM_ERR_CONFIG. */
int nsm_app_config_check(const nsm_app_config *cfg);
/** The limits a user path is checked against in cfg: nominal geometry, workspace, joint limits, speed
 *  and torque limits, the usable K_i and the estimated/nominal length ratio (envelope check for the NSMC law). */
void nsm_app_path_limits(const nsm_app_config *cfg, nsm_path_limits *lim);
/** Build and check cfg->user_path (NSM_PATH_OK for DEFAULT); *tr gets its segment when non-NULL and OK. */
nsm_path_reason nsm_app_path_reason(const nsm_app_config *cfg, nsm_traj *tr);
/** nsm_app_config_check but the user path's point scan, for a caller that scans it itself (nsm_path_scan: the board,
 *  over ticks): NSM_OK with the user path's segment in *tr and its limits in *lim (a DEFAULT path: *tr unchanged),
 *  else NSM_ERR_CONFIG (NSM_ERR_ARG: NULL) with *why the path's reason if the path's values are what it refuses. */
int nsm_app_config_check_unscanned(const nsm_app_config *cfg, nsm_traj *tr, nsm_path_limits *lim, nsm_path_reason *why);
/** Why nsm_app_config_check refuses cfg if the user path is what it refuses (the rest valid), else NSM_PATH_OK. */
nsm_path_reason nsm_app_config_path_refusal(const nsm_app_config *cfg);

#endif /* NSM_APP_CONFIG_H */
