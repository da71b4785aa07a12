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
 * Parts (each with its header and Unity test): nsm_app_config.h (configuration,
 * defaults, check), nsm_link.h (drive link: receive, plausibility), nsm_tx.h (TX
 * budget, pending commands), nsm_super.h (supervision checks), nsm_safe.h (IDLE
 * confirmed by each drive's heartbeat in FAULT), nsm_counters.h.
 * This file: states, segments, requests and the tick that runs the parts.
 *
 * The struct is caller-allocated; treat its fields as private and use the
 * accessors. No heap, no recursion, bounded loops; integer-only in the
 * fixed-point build.
 */
#ifndef NSM_APP_H
#define NSM_APP_H

#include <stdint.h>

#include "nsm_app_config.h"
#include "nsm_board.h"
#include "nsm_counters.h"
#include "nsm_ctrl.h"
#include "nsm_err.h"
#include "nsm_hal.h"
#include "nsm_link.h"
#include "nsm_loopmon.h"
#include "nsm_proto.h"
#include "nsm_safe.h"
#include "nsm_super.h"
#include "nsm_traj.h"
#include "nsm_tx.h"

/** Application state (Board_Status.Ctrl_State; values never change meaning). */
typedef enum {
    NSM_APP_BOOT = 0,        /**< initialised, no tick yet */
    NSM_APP_WAIT_DRIVES = 1, /**< waiting for both heartbeats (no axis error) and both encoder streams */
    NSM_APP_ENABLING = 2,    /**< torque mode + closed loop requested; zero torque sent every tick */
    NSM_APP_APPROACH = 3,    /**< quintic move from the measured position to the path start + offset */
    NSM_APP_TRACKING = 4,    /**< following the path (the paper's circle) */
    NSM_APP_HOLD = 5,        /**< holding the approach target before tracking */
    NSM_APP_FAULT = 6, /**< latched fault: zero torque, drives IDLE (and estopped for ESTOP), re-sent until confirmed */
    NSM_APP_STOPPED = 7 /**< laps done: holding the path's end point under control */
} nsm_app_state;

/** Most frames taken from nsm_hal_can_recv per tick (the rest wait for the next tick). */
#define NSM_APP_RX_MAX_PER_TICK NSM_LINK_RX_MAX_PER_TICK
/** Most queued command frames (mode, axis state, estop, clear errors) sent per tick. */
#define NSM_APP_CMD_FRAMES_PER_TICK NSM_TX_CMD_FRAMES_PER_TICK
/** Ticks in FAULT, counted from the fault tick, on which zero torque is sent. */
#define NSM_APP_FAULT_ZERO_TORQUE_TICKS 2u

/** Per-drive link data, latest received values (see nsm_link_drive). */
typedef nsm_link_drive nsm_app_drive;

/** The application (caller-allocated; fields are private). */
typedef struct nsm_app_s {
    nsm_app_config cfg;
    int config_ok;
    nsm_ctrl ctrl;
    nsm_app_state state;
    nsm_fault fault;
    uint8_t fault_axis;        /**< drive (1, 2) the latched fault came from, 0 if none/both */
    uint32_t fault_zero_left;  /**< zero-torque ticks still to send in FAULT */
    nsm_link link;             /**< drive link: latest heartbeats and encoder samples */
    nsm_tx tx;                 /**< TX budget of the tick and pending command frames */
    nsm_super super;           /**< supervisor thresholds and timers */
    nsm_loopmon mon;           /**< loop-health monitor of the closed-loop states (monitor_step) */
    nsm_safe safe;             /**< FAULT: IDLE / Estop re-sent until each drive's heartbeat confirms IDLE */
    nsm_app_counters cnt;
    nsm_can_health health;
    nsm_traj seg;              /**< current trajectory segment */
    uint64_t seg_ticks;        /**< ticks since the segment started */
    uint64_t seg_end_ticks;    /**< segment length in ticks (0 = endless) */
    uint64_t approach_ticks, hold_ticks, track_ticks; /**< segment lengths (track: 0 = endless) */
    uint64_t settle_ticks;     /**< gravity settle at the start of the approach (cfg.ctrl.settle_s), ticks */
    nsm_wvec2 settle_q_rad;    /**< joint angles the settle holds (measured on entering APPROACH; after a return,
                                    the target's), rad */
    uint64_t return_ticks;     /**< a recovery's joint-space return at the start of the approach, ticks (0: none) */
    nsm_traj return_seg;       /**< its move in joint space (nsm_traj's m, m/s fields carry rad, rad/s) */
    int recovering;            /**< 1 from a fault's clear to the next approach, which then starts with the return */
    int gravity_checked;       /**< 1 once the settle's gravity estimate was checked against the path (GRAVITY_LIMIT) */
    unsigned gravity_point;    /**< next check point of cfg.path the gravity scan evaluates (one per settle tick) */
    int gravity_unknown;       /**< 1 if a point was out of reach / singular on the settle pose's branch */
    nsm_vec2 gravity_peak_Nm;  /**< peak |tau| of the learned gravity plus the path's dynamics so far, N*m */
    nsm_path_limits path_lim;  /**< cfg's path limits (nsm_app_path_limits at the approach's start) */
    nsm_vec2 target_m;         /**< approach target */
    uint32_t settled_ticks;    /**< HOLD: ticks since every |Delta X_i| was last above NSM_APP_SETTLE_M */
    nsm_vec2 path_start_m;     /**< start point of cfg.path (computed once by nsm_app_init), m */
    uint32_t state_ticks;      /**< ticks in the current state */
    uint32_t ticks_since_step; /**< ticks since the last controller step */
    nsm_vec2 tau_cmd_Nm;       /**< torque last sent */
    nsm_ctrl_out out;          /**< last controller output */
    nsm_traj_sample ref;       /**< last reference sample */
    nsm_traj_sample ref_next;  /**< the next step's reference sample, evaluated by the housekeeping part */
    uint64_t ref_next_t_us;    /**< its time into app->seg, us */
    int ref_next_valid;        /**< 1 while ref_next is app->seg at ref_next_t_us (cleared when app->seg changes) */
    uint64_t tick_t0_us;       /**< nsm_hal_time_us() at the start of the tick's control part */
    uint32_t status_phase, telemetry_phase;
    int run;         /**< 1: enable when both drives are ready (cfg.autostart, or nsm_app_start) */
    nsm_board board; /**< the board protocol's handler (nsm_board.h) */
    /* Requests from other contexts: each has one writer (see nsm_app.c). */
    volatile uint32_t estop_requests, estop_seen;
    volatile uint32_t clear_requests, clear_seen;
    volatile uint32_t overrun_reports, overrun_seen;
    volatile uint32_t port_fault; /**< nsm_fault a port reported (nsm_app_report_port_fault), 0 if none */
    uint8_t cfg_lost; /**< 1: the store's record was lost at boot (nsm_board_boot): CONFIG_LOST every tick until a
                           SAVE or LOAD succeeds */
} nsm_app;

/** Initialise app with a copy of cfg (no HAL calls). Returns NSM_OK, NSM_ERR_ARG (NULL), or NSM_ERR_CONFIG:
 *  then the app starts latched in FAULT / CONFIG_INVALID and nsm_app_clear_faults cannot leave it. */
int nsm_app_init(nsm_app *app, const nsm_app_config *cfg);
/** One control tick (call every cfg.tick_us): nsm_app_tick_control, then nsm_app_tick_housekeeping. */
void nsm_app_tick(nsm_app *app);
/** The torque path of a tick (the board's 1 kHz timer interrupt): drain CAN, requests, supervision, the
 *  controller step and its torque frames, the queued commands. Follow it with nsm_app_tick_housekeeping. */
void nsm_app_tick_control(nsm_app *app);
/** The rest of the tick, in the same order as nsm_app_tick (a lower-priority context on the board, before the
 *  next control part): board protocol, status and telemetry, the next step's reference, watchdog refresh. */
void nsm_app_tick_housekeeping(nsm_app *app);
/** A port reports a missed tick deadline: counted, and the next tick latches TICK_OVERRUN. */
void nsm_app_report_overrun(nsm_app *app);
/** Share of a joint's torque limit the learned gravity plus the path's nominal dynamics may need after the gravity
 * settle (nsm_path_torque_peak along cfg.path); more latches GRAVITY_LIMIT before the move starts. */
#define NSM_APP_GRAVITY_SHARE 0.9
/** A recovery's return (nsm_app.c, plan_return): its duration is at least this times the largest joint move over
 *  qd_max (a quintic's peak speed 1.875 dq / T, kept below half qd_max), s*rad/s per rad. */
#define NSM_APP_RETURN_PEAK_FACTOR 3.75
/** Longest return, s (a longer move is as fast as it must be). */
#define NSM_APP_RETURN_MAX_S 5.0
/** The return's hold at the target after its move, ms (the joint PD's lag decays). */
#define NSM_APP_RETURN_DWELL_MS 200u

/** A one-shot move (a LINE or P2P path) starts only from a settled hold (docs/design.md, "The speed envelope of a
 * path"): after hold_us, HOLD lasts until every |Delta X_i| has stayed below NSM_APP_SETTLE_M (m) for
 * NSM_APP_SETTLE_TICKS ticks, at most NSM_APP_SETTLE_MAX_US (us) past hold_us (then the move starts: a slow
 * residual is not a fault; the tracking's monitors watch it: at k = 1.9 with 2 kg the tuned preset's hold is still
 * 0.13 mm off after 10 s). */
#define NSM_APP_SETTLE_M 0.00005
#define NSM_APP_SETTLE_TICKS 100u
#define NSM_APP_SETTLE_MAX_US 10000000u

/** A port reports a condition the board cannot run with (e.g. NSM_FAULT_HSE_NOT_READY): the next tick latches
 *  code, and every later tick again, so it is never cleared (until re-init). */
void nsm_app_report_port_fault(nsm_app *app, nsm_fault code);
/** Request an emergency stop: the next tick latches ESTOP (zero torque, IDLE, Estop to both drives). */
void nsm_app_request_estop(nsm_app *app);
/** Request leaving FAULT (once its zero-torque/IDLE sequence is sent): Clear_Errors to both drives, then
 *  WAIT_DRIVES. Also sends Clear_Errors from WAIT_DRIVES. Ignored in other states and for CONFIG_INVALID. */
void nsm_app_clear_faults(nsm_app *app);

/** Replace the configuration (the board protocol's writes) without a re-init: the link data, counters,
 *  state and latched fault stay. Only at rest (BOOT, FAULT, WAIT_DRIVES without a run requested):
 *  NSM_ERR_STATE otherwise; NSM_ERR_CONFIG (nothing changes) if cfg fails the checks of nsm_app_init. A user
 *  path becomes the tracked path, as at nsm_app_init (its whole check runs here: 67 points, several ms on the board;
 *  the board protocol spreads it over ticks, nsm_app_reconfigure_scanned). A valid configuration makes a
 *  CONFIG_INVALID fault clearable. Call from the tick's context. */
int nsm_app_reconfigure(nsm_app *app, const nsm_app_config *cfg);
/** nsm_app_reconfigure for a cfg whose user path the caller has checked (nsm_app_config_check_unscanned, then
 *  nsm_path_scan to NSM_PATH_OK): the same but the path's scan; path (the scanned segment; NULL for a DEFAULT user
 *  path: cfg->path) becomes the tracked path. */
int nsm_app_reconfigure_scanned(nsm_app *app, const nsm_app_config *cfg, const nsm_traj *path);
/** Request a run: from WAIT_DRIVES the board enables the drives once both are ready. NSM_ERR_STATE in FAULT
 *  (clear first) or while already running. Call from the tick's context. */
int nsm_app_start(nsm_app *app);
/** Stop a run without a fault: zero torque, IDLE to both drives, back to WAIT_DRIVES until the next start
 *  (in FAULT: no run after the clear). Call from the tick's context. */
int nsm_app_stop(nsm_app *app);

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
