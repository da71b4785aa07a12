/**
 * @file nsm_app.h
 * The firmware application: every port calls nsm_app_tick() once per control
 * tick (1 kHz timer interrupt, Linux timer, or the lockstep simulation). The
 * tick drains CAN, supervises both drives, runs the controller and sends the
 * torques and the board's frames, using only nsm_hal_* for I/O and time.
 *
 * State machine (values are the DBC's Board_Status.Ctrl_State):
 *   BOOT -> WAIT_DRIVES -> ENABLING -> APPROACH -> HOLD -> TRACKING -> STOPPED,
 *   any state -> FAULT (latched) -> nsm_app_clear_faults() -> WAIT_DRIVES.
 * Details, timeouts and fault reactions: docs/protocol.md.
 *
 * The struct is caller-allocated; treat its fields as private and use the
 * accessors. No heap, no recursion, bounded loops; integer-only in the
 * fixed-point build.
 */
#ifndef NSM_APP_H
#define NSM_APP_H

#include <stdint.h>

#include "nsm_ctrl.h"
#include "nsm_err.h"
#include "nsm_hal.h"
#include "nsm_proto.h"
#include "nsm_traj.h"

/** Application state (Board_Status.Ctrl_State; values never change meaning). */
typedef enum {
    NSM_APP_BOOT = 0,        /**< initialised, no tick yet */
    NSM_APP_WAIT_DRIVES = 1, /**< waiting for both heartbeats (no axis error) and both encoder streams */
    NSM_APP_ENABLING = 2,    /**< torque mode + closed loop requested; zero torque sent every tick */
    NSM_APP_APPROACH = 3,    /**< quintic move from the measured position to the path start + offset */
    NSM_APP_TRACKING = 4,    /**< following the path (the paper's circle) */
    NSM_APP_HOLD = 5,        /**< holding the approach target before tracking */
    NSM_APP_FAULT = 6,       /**< latched fault: zero torque, drives IDLE (and estopped for ESTOP) */
    NSM_APP_STOPPED = 7      /**< laps done: holding the path's end point under control */
} nsm_app_state;

/** Most frames taken from nsm_hal_can_recv per tick (the rest wait for the next tick). */
#define NSM_APP_RX_MAX_PER_TICK 32u
/** Most queued command frames (mode, axis state, estop, clear errors) sent per tick. */
#define NSM_APP_CMD_FRAMES_PER_TICK 2u
/** Ticks in FAULT, counted from the fault tick, on which zero torque is sent. */
#define NSM_APP_FAULT_ZERO_TORQUE_TICKS 2u

/** Configuration. nsm_app_default_config() gives the defaults noted per field. */
typedef struct {
    nsm_ctrl_config ctrl;            /**< control law and gains (default: NSM_PRESET_TUNED) */
    nsm_traj path;                   /**< tracking path (default: nsm_traj_paper_circle) */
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
    uint32_t status_period_ticks;    /**< Board_Status period (default 10) */
    uint32_t tx_frames_per_tick;     /**< most frames handed to the HAL per tick (default 3: bxCAN's TX
                                          mailboxes); torque first, then commands, then board frames */
    uint32_t telemetry_period_ticks; /**< Board_Telemetry period (default 2) */
    nsm_real q_min_rad[2];           /**< joint limits, rad (default q1 +-3.1, q2 +-3.0) */
    nsm_real q_max_rad[2];
    nsm_real r_min_m;                /**< workspace: |X| of the end effector in [r_min, r_max], m */
    nsm_real r_max_m;                /**< (default 0.2 .. 0.82; the arm reaches 0.15 .. 0.85) */
} nsm_app_config;

/** Per-drive link data, latest received values. */
typedef struct {
    nsm_proto_heartbeat hb;   /**< latest heartbeat */
    uint32_t hb_age_ticks;    /**< ticks since it arrived (0 = this tick), saturating */
    uint8_t hb_seen;          /**< a heartbeat arrived since init */
    uint8_t hb_new;           /**< a heartbeat arrived since the last Clear_Errors / Set_Axis_State
                                   to this drive (and since entering WAIT_DRIVES): it reflects them */
    nsm_proto_encoder enc;    /**< latest valid encoder sample */
    uint32_t enc_age_ticks;   /**< ticks since it arrived (0 = this tick), saturating */
    uint8_t enc_seen;         /**< a valid sample arrived since init */
    uint8_t enc_fresh;        /**< the sample has not been used by a controller step yet */
    uint8_t enc_bad;          /**< a NaN/Inf/out-of-range or implausible sample arrived this tick */
    uint8_t enc_overspeed;    /**< a sample faster than qd_max_rad_s arrived this tick */
    uint8_t enc_beyond_limit; /**< a late (unused) sample outside the joint limits arrived this tick */
    uint8_t enc_raw[8];       /**< payload of the latest accepted encoder frame */
    uint32_t enc_replays;     /**< stale samples (bit-identical repeats or out of order, while moving)
                                   since the latest fresh sample */
    uint8_t ooo_raw[8];       /**< payload of the latest sample rejected as out of order */
    uint8_t ooo_run;          /**< samples rejected as out of order since the latest accepted one */
} nsm_app_drive;

/** Counters (free-running, wrapping). */
typedef struct {
    uint32_t ticks;            /**< completed ticks */
    uint32_t rx_frames;        /**< frames taken from the HAL */
    uint32_t rx_malformed;     /**< protocol id, wrong DLC */
    uint32_t rx_unknown;       /**< id not in the protocol */
    uint32_t rx_ignored;       /**< protocol id the board does not consume (commands, board frames) */
    uint32_t rx_bad_value;     /**< encoder sample NaN/Inf/out of range */
    uint32_t rx_replayed;      /**< encoder frames bit-identical to the previous one while moving (not used) */
    uint32_t rx_implausible;   /**< encoder samples whose jump, speed or speed change is implausible */
    uint32_t rx_out_of_order;  /**< encoder samples behind the latest accepted one along the motion (not used) */
    uint32_t tx_frames;        /**< frames accepted by nsm_hal_can_send */
    uint32_t tx_failed;        /**< frames nsm_hal_can_send refused */
    uint32_t tx_deferred;      /**< frames held back by the per-tick budget (commands: next tick; board frames: skipped) */
    uint32_t ctrl_steps;       /**< controller steps */
    uint32_t torque_holds;     /**< active ticks that re-sent the previous torque (sample 1 tick old) */
    uint32_t torque_zeroed;    /**< active ticks that sent zero torque (sample older than the hold) */
    uint32_t overruns;         /**< overruns reported by the port */
    uint32_t tick_time_last_us; /**< duration of the last tick, us */
    uint32_t tick_time_max_us; /**< longest tick since init, us (Board_Status.Tick_Time_Max) */
} nsm_app_counters;

/** The application (caller-allocated; fields are private). */
typedef struct {
    nsm_app_config cfg;
    int config_ok;
    nsm_ctrl ctrl;
    nsm_app_state state;
    nsm_fault fault;
    uint8_t fault_axis;        /**< drive (1, 2) the latched fault came from, 0 if none/both */
    uint32_t fault_zero_left;  /**< zero-torque ticks still to send in FAULT */
    nsm_app_drive drive[2];
    nsm_app_counters cnt;
    nsm_can_health health;
    nsm_traj seg;              /**< current trajectory segment */
    uint64_t seg_ticks;        /**< ticks since the segment started */
    uint64_t seg_end_ticks;    /**< segment length in ticks (0 = endless) */
    uint64_t approach_ticks, hold_ticks, track_ticks; /**< segment lengths (track: 0 = endless) */
    nsm_vec2 target_m;         /**< approach target */
    nsm_vec2 path_start_m;     /**< start point of cfg.path (computed once by nsm_app_init), m */
    uint32_t state_ticks;      /**< ticks in the current state */
    uint32_t ticks_since_step; /**< ticks since the last controller step */
    nsm_vec2 tau_cmd_Nm;       /**< torque last sent */
    nsm_ctrl_out out;          /**< last controller output */
    nsm_traj_sample ref;       /**< last reference sample */
    nsm_real r2_min, r2_max;   /**< squared workspace radii, m^2 */
    uint32_t pending;          /**< queued command frames (bit set, internal order) */
    uint32_t tx_left;          /**< frames this tick may still hand to the HAL */
    uint32_t error_passive_age; /**< consecutive ticks in CAN error-passive */
    uint32_t track_err_age;    /**< consecutive steps with |X - X_d| above track_err_max_m */
    nsm_real track_err2_max;   /**< track_err_max_m squared, m^2 */
    nsm_real tick_s;           /**< tick period, s */
    nsm_real late_steps_max;   /**< feedback_timeout_ticks + 1 (at most 100): how many steps a late sample lags */
    uint32_t status_phase, telemetry_phase;
    /* Requests from other contexts: each has one writer (see nsm_app.c). */
    volatile uint32_t estop_requests, estop_seen;
    volatile uint32_t clear_requests, clear_seen;
    volatile uint32_t overrun_reports, overrun_seen;
} nsm_app;

/** Fill cfg with the defaults (see nsm_app_config). */
void nsm_app_default_config(nsm_app_config *cfg);
/** Initialise app with a copy of cfg (no HAL calls). Returns NSM_OK, NSM_ERR_ARG (NULL), or NSM_ERR_CONFIG:
 *  then the app starts latched in FAULT / CONFIG_INVALID and nsm_app_clear_faults cannot leave it. */
int nsm_app_init(nsm_app *app, const nsm_app_config *cfg);
/** One control tick (call every cfg.tick_us, e.g. from the 1 kHz timer interrupt). */
void nsm_app_tick(nsm_app *app);
/** A port reports a missed tick deadline: counted, and the next tick latches TICK_OVERRUN. */
void nsm_app_report_overrun(nsm_app *app);
/** Request an emergency stop: the next tick latches ESTOP (zero torque, IDLE, Estop to both drives). */
void nsm_app_request_estop(nsm_app *app);
/** Request leaving FAULT (once its zero-torque/IDLE sequence is sent): Clear_Errors to both drives, then
 *  WAIT_DRIVES. Also sends Clear_Errors from WAIT_DRIVES. Ignored in other states and for CONFIG_INVALID. */
void nsm_app_clear_faults(nsm_app *app);

/** Current state. */
nsm_app_state nsm_app_get_state(const nsm_app *app);
/** Latched fault code (NSM_FAULT_NONE unless in FAULT). */
nsm_fault nsm_app_get_fault(const nsm_app *app);
/** Drive (1 or 2) whose frames caused the latched fault, 0 if the fault is not a drive's. */
uint8_t nsm_app_get_fault_axis(const nsm_app *app);
/** Output of the last controller step (zeroed before the first). */
const nsm_ctrl_out *nsm_app_last_output(const nsm_app *app);
/** Reference sample of the last controller step. */
const nsm_traj_sample *nsm_app_last_reference(const nsm_app *app);
/** Torque last sent to the drives, N*m (zero outside the controlled states). */
nsm_vec2 nsm_app_torque_cmd(const nsm_app *app);
/** Counters. */
const nsm_app_counters *nsm_app_get_counters(const nsm_app *app);
/** Link data of drive axis (1 or 2), or NULL. */
const nsm_app_drive *nsm_app_get_drive(const nsm_app *app, uint8_t axis);
/** Name of a state ("BOOT", ..., as in the DBC), or "?" for an unknown value. */
const char *nsm_app_state_name(nsm_app_state s);
/** Name of a fault code ("NONE", ..., as in the DBC's Fault_Code table), or "?" for an unknown value. */
const char *nsm_app_fault_name(nsm_fault f);

#endif /* NSM_APP_H */
