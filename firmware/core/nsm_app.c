/**
 * @file nsm_app.c
 * The firmware application: states, segments, requests and the tick that runs
 * the parts (nsm_link, nsm_tx, nsm_super). See nsm_app.h and docs/protocol.md.
 *
 * Design choices (also in docs/protocol.md, "Board behaviour"):
 *  - Freshness. A controller step runs only on a tick where a new encoder
 *    sample arrived from *both* drives; each sample feeds at most one step.
 *    If the older of the two newest samples is 1 tick old
 *    (cfg.feedback_hold_ticks), the torque sent on the previous tick is sent
 *    again: one late frame is normal jitter between the drives' 1 ms clocks
 *    and the board's tick, and re-sending keeps the drives' 10 ms watchdog fed
 *    with a torque that was computed from data at most 1 ms older. Older than
 *    that, zero torque is sent (never a torque computed from stale data), and
 *    older than cfg.feedback_timeout_ticks latches FEEDBACK_TIMEOUT. The next
 *    step integrates over the whole gap (dt = ticks since the last step).
 *  - FAULT: zero torque on the fault tick itself and the next one, Set_Axis_State
 *    IDLE to both drives on the next tick, Estop to both on the tick after
 *    (ESTOP only); frames the HAL refuses are retried on later ticks. A queued
 *    enable request is dropped on the fault tick, so it can never go out late.
 *    IDLE (and Estop) are sent again until each drive's heartbeat confirms IDLE
 *    (nsm_safe.h: bounded tries, then SAFE_STATE_UNCONFIRMED), and again to a
 *    drive that leaves IDLE while the board is in FAULT.
 *  - STOPPED holds the path's end point under control (drives stay in closed
 *    loop, every supervision stays active): on a vertical arm, IDLE would drop
 *    it. Estop (nsm_app_request_estop) is the way to switch the drives off.
 *  - Requests from other contexts (estop, clear, overrun) are counters with a
 *    single writer each: the caller increments *_requests, the tick copies it
 *    into *_seen. Aligned 32-bit loads and stores are atomic on Cortex-M, so
 *    no interrupt masking is needed.
 */
#include "nsm_app.h"

#include <stddef.h>
#include <string.h>

static uint32_t sat_inc(uint32_t v) { return v == UINT32_MAX ? v : v + 1u; }

/* Only at init: 64-bit division is a library call on Cortex-M. */
static uint64_t div_ceil_u64(uint64_t a, uint64_t b) { return a / b + (a % b != 0u ? 1u : 0u); }

static void set_state(nsm_app *app, nsm_app_state s)
{
    app->state = s;
    app->state_ticks = 0u;
}

/* The link's thresholds from the configuration. */
static void link_limits(const nsm_app_config *cfg, nsm_link_limits *lim)
{
    unsigned i;
    lim->tick_s = nsm_acc_to_real(nsm_acc_from_us(cfg->tick_us));
    lim->feedback_timeout_ticks = cfg->feedback_timeout_ticks;
    lim->late_steps_max =
        nsm_from_int((int32_t)(cfg->feedback_timeout_ticks < 99u ? cfg->feedback_timeout_ticks + 1u : 100u));
    lim->max_jump_rad = cfg->max_jump_rad;
    lim->max_dqd_rad_s = cfg->max_dqd_rad_s;
    lim->qd_max_rad_s = cfg->qd_max_rad_s;
    /* 2 / (bandwidth x tick), at most 100 ticks (a bandwidth below 20 rad/s at 1 kHz) */
    lim->vel_lag_ticks = nsm_min(
        nsm_from_int(100),
        nsm_div(nsm_from_int(2), nsm_max(nsm_mul(cfg->vel_est_bw_rad_s, lim->tick_s), NSM_R(0.02f))));
    for (i = 0; i < 2u; i++) {
        lim->q_min_rad[i] = cfg->q_min_rad[i];
        lim->q_max_rad[i] = cfg->q_max_rad[i];
    }
}

/* Latched until re-init; the first ticks send zero torque and IDLE like any fault, which
 * needs a budget of both frames per tick whatever the rejected configuration says. */
static void latch_config_invalid(nsm_app *app)
{
    if (app->cfg.tx_frames_per_tick < 2u) app->cfg.tx_frames_per_tick = 2u;
    app->state = NSM_APP_FAULT;
    app->fault = NSM_FAULT_CONFIG_INVALID;
    app->fault_zero_left = NSM_APP_FAULT_ZERO_TORQUE_TICKS;
    app->tx.pending = NSM_TX_IDLE1 | NSM_TX_IDLE2;
    nsm_safe_start(&app->safe, 0);
}

int nsm_app_init(nsm_app *app, const nsm_app_config *cfg)
{
    nsm_link_limits lim;
    int ok;
    if (app == NULL || cfg == NULL) return NSM_ERR_ARG;
    memset(app, 0, sizeof *app);
    app->cfg = *cfg;
    app->cfg.ctrl.drive_vel_bw_rad_s = cfg->vel_est_bw_rad_s; /* the encoder schedule's velocity filter needs it */
    link_limits(cfg, &lim);
    nsm_link_init(&app->link, &lim);
    ok = nsm_app_config_check(cfg) == NSM_OK && nsm_ctrl_init(&app->ctrl, &app->cfg.ctrl) == NSM_OK;
    /* a user path (checked by nsm_app_config_check) replaces the configured one */
    if (ok && cfg->user_path.type != NSM_PATH_DEFAULT) ok = nsm_app_path_reason(cfg, &app->cfg.path) == NSM_PATH_OK;
    if (ok) {
        /* once, not in the tick that enters APPROACH */
        nsm_traj_start(&app->cfg.path, &app->path_start_m);
        nsm_ctrl_prepare_dt(&app->ctrl, cfg->tick_us);
    }
    nsm_super_init(&app->super, cfg);
    if (ok)
        nsm_loopmon_init(&app->mon, &cfg->mon, nsm_acc_to_real(nsm_acc_from_us(cfg->tick_us)),
                         cfg->ctrl.tau_max_Nm);
    /* Status on tick 0, 10, ...; telemetry on the odd ticks, so the two never share a tick. */
    app->status_phase = 0u;
    app->telemetry_phase = cfg->telemetry_period_ticks > 1u ? 1u : 0u;
    app->config_ok = ok;
    app->run = cfg->autostart != 0;
    if (cfg->tick_us > 0u) {
        app->approach_ticks = div_ceil_u64(cfg->approach_us, cfg->tick_us);
        app->hold_ticks = div_ceil_u64(cfg->hold_us, cfg->tick_us);
        app->settle_ticks = 0u;
        if (ok && cfg->ctrl.settle_s > 0) {
            /* whole ms (at most an hour), then ticks */
            uint64_t settle_ms = (uint64_t)nsm_to_scaled_int(cfg->ctrl.settle_s, NSM_R(1000.0), 0, 3600000);
            app->settle_ticks = div_ceil_u64(settle_ms * 1000u, cfg->tick_us);
        }
        app->track_ticks = div_ceil_u64((uint64_t)cfg->laps * app->cfg.path.duration_us, cfg->tick_us);
    }
    if (!ok) {
        latch_config_invalid(app);
        return NSM_ERR_CONFIG;
    }
    set_state(app, NSM_APP_BOOT);
    return NSM_OK;
}

/* ---- sending ---- */

static void send_zero_torque(nsm_app *app)
{
    app->tau_cmd_Nm.v[0] = 0;
    app->tau_cmd_Nm.v[1] = 0;
    nsm_tx_send_torque(&app->tx, &app->cnt, &app->tau_cmd_Nm);
}

/* Queued commands (see nsm_tx_flush); heartbeats received so far predate a command sent to
 * a drive: wait for one that reflects it. */
static void flush_pending(nsm_app *app, uint32_t carried)
{
    uint32_t sent = nsm_tx_flush(&app->tx, &app->cnt, carried);
    if (sent & NSM_TX_HB_RESET1) app->link.drive[0].hb_new = 0u;
    if (sent & NSM_TX_HB_RESET2) app->link.drive[1].hb_new = 0u;
    nsm_safe_sent(&app->safe, sent);
}

/* FAULT: IDLE (and Estop) again to a drive whose heartbeat does not confirm IDLE (nsm_safe.h); a drive
 * still refusing after the last try replaces the latched code with SAFE_STATE_UNCONFIRMED. */
static void confirm_safe_state(nsm_app *app)
{
    uint8_t refusing = 0u;
    app->tx.pending |= nsm_safe_tick(&app->safe, app->link.drive, app->tx.pending, &refusing);
    if (refusing != 0u && app->fault != NSM_FAULT_SAFE_STATE_UNCONFIRMED) {
        app->fault = NSM_FAULT_SAFE_STATE_UNCONFIRMED;
        app->fault_axis = refusing;
    }
}

/* ---- faults ---- */

static void enter_fault(nsm_app *app, nsm_fault code)
{
    /* Only a clear requested while this fault is latched may clear it: drop any request from before
     * it, or taken in the same tick as the event that latched it. */
    app->clear_seen = app->clear_requests;
    if (app->state == NSM_APP_FAULT) {
        if (code == NSM_FAULT_ESTOP) {
            app->tx.pending |= NSM_TX_ESTOP1 | NSM_TX_ESTOP2;
            nsm_safe_add_estop(&app->safe);
        }
        return;
    }
    set_state(app, NSM_APP_FAULT);
    app->fault = code;
    app->tx.pending &= ~(uint32_t)(NSM_TX_ENABLE | NSM_TX_CLEAR);
    app->tx.pending |= NSM_TX_IDLE1 | NSM_TX_IDLE2;
    if (code == NSM_FAULT_ESTOP) app->tx.pending |= NSM_TX_ESTOP1 | NSM_TX_ESTOP2;
    nsm_safe_start(&app->safe, code == NSM_FAULT_ESTOP);
    send_zero_torque(app);
    app->fault_zero_left = NSM_APP_FAULT_ZERO_TORQUE_TICKS - 1u;
}

static void fault_axis(nsm_app *app, nsm_fault code, unsigned idx)
{
    if (app->state != NSM_APP_FAULT) app->fault_axis = (uint8_t)(idx + 1u);
    enter_fault(app, code);
}

/* ---- segments ---- */

static void start_segment(nsm_app *app, uint64_t end_ticks)
{
    app->seg_ticks = 0u;
    app->seg_end_ticks = end_ticks;
    app->ref_next_valid = 0; /* app->seg was just replaced */
}

/* Time into the segment of the trajectory sample the next controller step uses, us; 0 if that step is the
 * return's or the gravity settle's (no sample of app->seg). */
static int step_time_us(const nsm_app *app, uint64_t *t_us)
{
    uint64_t t;
    if (app->state == NSM_APP_APPROACH) {
        uint64_t pre_ticks = app->return_ticks + app->settle_ticks; /* the approach's return and settle */
        if (app->seg_ticks < pre_ticks) return 0;
        t = app->seg_ticks - pre_ticks;
    } else {
        t = app->seg_ticks;
    }
    *t_us = t * (uint64_t)app->cfg.tick_us;
    return 1;
}

/* Housekeeping: the trajectory sample of the next tick's step, evaluated ahead (the segment and the time it
 * will have are known once this tick's control part has run), so the control part only copies it. */
static void prepare_reference(nsm_app *app)
{
    uint64_t t_us;
    app->ref_next_valid = 0;
    if (!(app->state == NSM_APP_APPROACH || app->state == NSM_APP_HOLD || app->state == NSM_APP_TRACKING ||
          app->state == NSM_APP_STOPPED) ||
        !step_time_us(app, &t_us))
        return;
    nsm_traj_eval(&app->seg, t_us, &app->ref_next);
    app->ref_next_t_us = t_us;
    app->ref_next_valid = 1;
}

/* A recovery's approach starts with a return in joint space (docs/design.md, "The recovery's return"): after a
 * fault the drives were IDLE and the arm coasts, and the Cartesian law through a Jacobian estimate off by 10x
 * (est_scale 0.1) turned the hand-over from a moving arm into its limit cycle at the torque limits (OVERSPEED in
 * HOLD). The return moves the joints from q, at their speed qd, to the target's angles (nominal inverse kinematics,
 * the same elbow branch) with the settle's joint PD, no faster than half qd_max, holds them NSM_APP_RETURN_DWELL_MS
 * and so ends at rest at the target: the Cartesian approach then starts as at power-on. 1 if planned (q_target_rad set), 0 if not (no recovery, or no solution). */
static int plan_return(nsm_app *app, const nsm_wvec2 *q, const nsm_vec2 *qd, nsm_wvec2 *q_target_rad)
{
    nsm_vec2 q0, q1;
    nsm_real dq_max = 0, t_s;
    uint64_t t_us;
    unsigned i;
    app->return_ticks = 0u;
    if (!app->recovering) return 0;
    app->recovering = 0;
    if (nsm_kin_ik(&app->cfg.ctrl.geom_nominal, q, &app->target_m, app->cfg.ctrl.sin_q2_min, q_target_rad) != NSM_OK)
        return 0;
    for (i = 0; i < 2u; i++) {
        q0.v[i] = nsm_acc_to_real(q->v[i]);
        q1.v[i] = nsm_acc_to_real(q_target_rad->v[i]);
        dq_max = nsm_max(dq_max, nsm_abs(nsm_sub(q1.v[i], q0.v[i])));
    }
    /* a quintic move's peak speed is 1.875 dq / T: T >= 1.875 dq / (qd_max / 2), and at least the approach's */
    t_s = nsm_div(nsm_mul(NSM_R(NSM_APP_RETURN_PEAK_FACTOR), dq_max), app->cfg.qd_max_rad_s);
    t_us = 1000u * (uint64_t)nsm_to_scaled_int(nsm_min(t_s, NSM_R(NSM_APP_RETURN_MAX_S)), NSM_R(1000.0), 0, 3600000);
    if (t_us < app->cfg.approach_us) t_us = app->cfg.approach_us;
    nsm_traj_move_from(&app->return_seg, &q0, qd, &q1, (uint32_t)t_us);
    /* then the settle's PD holds q1 until its lag has decayed */
    app->return_ticks = div_ceil_u64(t_us + (uint64_t)NSM_APP_RETURN_DWELL_MS * 1000u, app->cfg.tick_us);
    return 1;
}

/* The approach's Cartesian move from the arm's state (q, qd) to the target: it starts where the arm is and as fast
 * as it moves (J(q) qd with the nominal geometry), so the reference does not ask a moving arm to stop at once; with a
 * gravity settle from rest (the settle holds the arm). */
static void plan_move(nsm_app *app, const nsm_wvec2 *q, const nsm_vec2 *qd)
{
    nsm_wvec2 xw;
    nsm_vec2 x0, v0;
    nsm_trig t;
    nsm_mat2 j;
    nsm_kin_trig(q, &t);
    nsm_kin_fk(&app->cfg.ctrl.geom_nominal, &t, &xw);
    nsm_kin_jacobian(&app->cfg.ctrl.geom_nominal, &t, &j);
    nsm_mat2_mul_vec(&j, qd, &v0);
    if (app->settle_ticks > 0u) v0.v[0] = v0.v[1] = 0;
    x0.v[0] = nsm_acc_to_real(xw.v[0]);
    x0.v[1] = nsm_acc_to_real(xw.v[1]);
    nsm_traj_move_from(&app->seg, &x0, &v0, &app->target_m, app->cfg.approach_us);
    app->ref_next_valid = 0; /* app->seg was just replaced */
}

/* APPROACH: [return (a recovery), settle (settle_s), Cartesian move]. After a return the move is planned again at
 * every return step, so it starts from the arm's state at the hand-over (at rest at the target); after a settle
 * it starts where the settle held the arm. */
static void enter_approach(nsm_app *app)
{
    nsm_wvec2 q;
    nsm_vec2 qd;
    q.v[0] = app->link.drive[0].enc.pos_rad;
    q.v[1] = app->link.drive[1].enc.pos_rad;
    qd.v[0] = app->link.drive[0].enc.vel_rad_s;
    qd.v[1] = app->link.drive[1].enc.vel_rad_s;
    app->settle_q_rad = q;
    app->gravity_checked = 0;
    app->gravity_point = 0u;
    app->gravity_unknown = 0;
    app->gravity_peak_Nm.v[0] = app->gravity_peak_Nm.v[1] = 0;
    nsm_app_path_limits(&app->cfg, &app->path_lim);
    app->target_m.v[0] = nsm_add(app->path_start_m.v[0], app->cfg.start_offset_m.v[0]);
    app->target_m.v[1] = nsm_add(app->path_start_m.v[1], app->cfg.start_offset_m.v[1]);
    (void)plan_return(app, &q, &qd, &app->settle_q_rad);
    plan_move(app, &q, &qd);
    nsm_ctrl_reset(&app->ctrl);
    nsm_ctrl_reset_gravity(&app->ctrl);
    app->ticks_since_step = 0u; /* the next tick's step is one tick after this */
    start_segment(app, app->return_ticks + app->settle_ticks + app->approach_ticks);
    nsm_super_track_restart(&app->super);
    nsm_loopmon_restart(&app->mon);
    set_state(app, NSM_APP_APPROACH);
}

/* The gravity scan: can the arm carry the path with the gravity the settle learned? One check point of cfg.path
 * per settle tick over the settle's last points (nsm_path_torque_point with that tick's theta_g, the settle pose's
 * elbow branch), so the tick's cost stays bounded; the rest, if the settle is shorter, at its end. */
static void gravity_scan_point(nsm_app *app)
{
    nsm_real g[2];
    nsm_vec2 tau;
    g[0] = nsm_acc_to_real(app->ctrl.theta_g[0]);
    g[1] = nsm_acc_to_real(app->ctrl.theta_g[1]);
    if (!nsm_path_torque_point(&app->cfg.path, &app->path_lim, nsm_sin(nsm_acc_to_real(app->settle_q_rad.v[1])) < 0, g,
                               app->gravity_point, &tau)) {
        app->gravity_unknown = 1;
    } else {
        app->gravity_peak_Nm.v[0] = nsm_max(app->gravity_peak_Nm.v[0], tau.v[0]);
        app->gravity_peak_Nm.v[1] = nsm_max(app->gravity_peak_Nm.v[1], tau.v[1]);
    }
    app->gravity_point++;
}

/* At the settle's end: the peak within NSM_APP_GRAVITY_SHARE of each torque limit; 0 if not (an arm too heavy for
 * its motors: refuse before moving, not saturate later). A point out of reach or singular on this branch is left
 * to the tracking's own checks. */
static int gravity_holdable(nsm_app *app)
{
    unsigned i, n = nsm_path_points(&app->cfg.path);
    while (app->gravity_point < n) gravity_scan_point(app); /* bounded: n <= 67 */
    if (app->gravity_unknown) return 1;
    for (i = 0; i < 2u; i++) {
        if (app->gravity_peak_Nm.v[i] > nsm_mul(NSM_R(NSM_APP_GRAVITY_SHARE), app->cfg.ctrl.tau_max_Nm[i])) return 0;
    }
    return 1;
}

static void enter_tracking(nsm_app *app)
{
    app->seg = app->cfg.path;
    if (app->cfg.reset_weights_at_tracking) nsm_ctrl_reset(&app->ctrl);
    else nsm_ctrl_restart(&app->ctrl);
    nsm_loopmon_restart(&app->mon);
    start_segment(app, app->track_ticks);
    set_state(app, NSM_APP_TRACKING);
}

/* A one-shot move (LINE, P2P) needs a settled start (NSM_APP_SETTLE_M). */
static int one_shot(const nsm_app *app)
{
    return app->cfg.path.kind == NSM_TRAJ_LINE || app->cfg.path.kind == NSM_TRAJ_MOVE;
}

static void enter_hold_or_tracking(nsm_app *app)
{
    if (app->cfg.hold_us == 0u && !one_shot(app)) {
        enter_tracking(app);
        return;
    }
    nsm_traj_hold(&app->seg, &app->target_m);
    app->settled_ticks = 0u;
    start_segment(app, app->hold_ticks > 0u ? app->hold_ticks : 1u);
    set_state(app, NSM_APP_HOLD);
}

/* HOLD's end: tracking, unless a one-shot move waits for a settled hold (NSM_APP_SETTLE_*; the segment is extended
 * by one tick at a time, bounded by NSM_APP_SETTLE_MAX_US). */
static void hold_done(nsm_app *app)
{
    uint64_t max_ticks = app->hold_ticks + NSM_APP_SETTLE_MAX_US / (app->cfg.tick_us > 0u ? app->cfg.tick_us : 1u);
    if (!one_shot(app) || app->settled_ticks >= NSM_APP_SETTLE_TICKS || app->seg_ticks >= max_ticks)
        enter_tracking(app);
    else
        app->seg_end_ticks = app->seg_ticks + 1u;
}

static void enter_stopped(nsm_app *app)
{
    nsm_traj_sample end;
    nsm_vec2 p;
    nsm_traj_eval(&app->cfg.path, (uint64_t)app->cfg.laps * (uint64_t)app->cfg.path.duration_us, &end);
    p.v[0] = nsm_acc_to_real(end.x_m.v[0]);
    p.v[1] = nsm_acc_to_real(end.x_m.v[1]);
    nsm_traj_hold(&app->seg, &p);
    nsm_ctrl_restart(&app->ctrl);
    nsm_loopmon_restart(&app->mon);
    start_segment(app, 0u);
    set_state(app, NSM_APP_STOPPED);
}

static void advance_segment(nsm_app *app)
{
    app->seg_ticks++;
    if (app->seg_end_ticks == 0u || app->seg_ticks < app->seg_end_ticks) return;
    switch (app->state) {
    case NSM_APP_APPROACH: enter_hold_or_tracking(app); break;
    case NSM_APP_HOLD: hold_done(app); break;
    case NSM_APP_TRACKING: enter_stopped(app); break;
    default: break;
    }
}

/* ---- supervision and control ---- */

/* Faults common to ENABLING and the controlled states (nsm_super_drives_fault); 1 if one latched. */
static int supervise_drives(nsm_app *app, int controlled)
{
    unsigned i = 0u;
    nsm_fault code = nsm_super_drives_fault(&app->cfg, app->link.drive, controlled, &i);
    if (code == NSM_FAULT_NONE) return 0;
    fault_axis(app, code, i);
    return 1;
}

/* The loop-health monitor in every closed-loop state (docs/design.md, "Loop-health monitor"), with the thresholds
 * of each: TRACKING and STOPPED (the hold after the path) as configured, restarted at their entry (the divergence
 * check against the smallest error since then, armed mon.settle_ticks after it); the approach's move and HOLD
 * (one run of the monitor, restarted when the approach starts) with the saturation and oscillation checks armed at
 * once and no divergence check (the approach is the reaching transient; TRACKING_ERROR bounds it). Not during the
 * approach's joint-space phases, a recovery's return and the gravity settle (a too heavy arm there is
 * GRAVITY_LIMIT's). */
static nsm_fault monitor_step(nsm_app *app, const nsm_ctrl_out *out)
{
    nsm_loopmon_config mc;
    if (app->state == NSM_APP_TRACKING || app->state == NSM_APP_STOPPED)
        return nsm_loopmon_step(&app->mon, &app->cfg.mon, &out->tau_Nm, &out->dx_m);
    if (app->state == NSM_APP_APPROACH && app->seg_ticks < app->return_ticks + app->settle_ticks) return NSM_FAULT_NONE;
    mc = app->cfg.mon;
    mc.settle_ticks = 0u;
    mc.div_ratio = 0;
    return nsm_loopmon_step(&app->mon, &mc, &out->tau_Nm, &out->dx_m);
}

/* A controller step on a fresh sample pair: joint limits, step, output checks, torque frames. */
static void controlled_step(nsm_app *app)
{
    nsm_app_drive *d1 = &app->link.drive[0];
    nsm_app_drive *d2 = &app->link.drive[1];
    nsm_meas m;
    const nsm_ctrl_out *out = &app->out;
    nsm_can_frame f[2];
    nsm_fault code;
    unsigned i;
    int rc;
    uint64_t pre_ticks = app->return_ticks + app->settle_ticks; /* the approach's return and settle */
    m.q_rad.v[0] = d1->enc.pos_rad;
    m.q_rad.v[1] = d2->enc.pos_rad;
    m.qd_rad_s.v[0] = d1->enc.vel_rad_s;
    m.qd_rad_s.v[1] = d2->enc.vel_rad_s;
    d1->enc_fresh = 0u;
    d2->enc_fresh = 0u;
    for (i = 0; i < 2u; i++) {
        nsm_real q = nsm_acc_to_real(m.q_rad.v[i]);
        if (q < app->cfg.q_min_rad[i] || q > app->cfg.q_max_rad[i]) {
            fault_axis(app, NSM_FAULT_JOINT_LIMIT, i);
            return;
        }
    }
    if (app->state == NSM_APP_APPROACH && app->settle_ticks > 0u && app->seg_ticks >= pre_ticks &&
        !app->gravity_checked) {
        app->gravity_checked = 1;
        if (!gravity_holdable(app)) {
            enter_fault(app, NSM_FAULT_GRAVITY_LIMIT);
            return;
        }
    }
    if (app->state == NSM_APP_APPROACH && app->seg_ticks < app->return_ticks) {
        nsm_traj_sample qr;
        nsm_traj_eval(&app->return_seg, app->seg_ticks * (uint64_t)app->cfg.tick_us, &qr);
        rc = nsm_ctrl_joint_step(&app->ctrl, &m, &qr, app->ticks_since_step * app->cfg.tick_us, &app->out);
        plan_move(app, &m.q_rad, &m.qd_rad_s);   /* the last one before the hand-over stands */
        nsm_traj_eval(&app->seg, 0u, &app->ref); /* the Cartesian reference reported: the move's start */
    } else if (app->state == NSM_APP_APPROACH && app->seg_ticks < pre_ticks) {
        rc = nsm_ctrl_settle_step(&app->ctrl, &m, &app->settle_q_rad, app->ticks_since_step * app->cfg.tick_us,
                                  &app->out);
        if (app->seg_ticks + nsm_path_points(&app->cfg.path) >= pre_ticks &&
            app->gravity_point < nsm_path_points(&app->cfg.path))
            gravity_scan_point(app);
    } else {
        uint64_t t_us = 0u;
        (void)step_time_us(app, &t_us); /* 1 here: past the settle */
        /* the housekeeping's sample if it is this one (the same function of the same segment and time) */
        if (app->ref_next_valid && app->ref_next_t_us == t_us)
            app->ref = app->ref_next;
        else
            nsm_traj_eval(&app->seg, t_us, &app->ref);
        app->ref_next_valid = 0;
        rc = nsm_ctrl_step(&app->ctrl, &m, &app->ref, app->ticks_since_step * app->cfg.tick_us, &app->out);
    }
    app->ticks_since_step = 0u;
    app->cnt.ctrl_steps++;
    if (rc != NSM_OK) {
        enter_fault(app, rc == NSM_ERR_SINGULAR ? NSM_FAULT_SINGULARITY : NSM_FAULT_ASSERT);
        return;
    }
    /* Encode both before sending either: a torque that fails its checks is never sent. */
    if (!nsm_super_torque_ok(&app->cfg, &out->tau_Nm) || nsm_proto_encode_torque(1u, out->tau_Nm.v[0], &f[0]) != NSM_OK
        || nsm_proto_encode_torque(2u, out->tau_Nm.v[1], &f[1]) != NSM_OK) {
        enter_fault(app, NSM_FAULT_NONFINITE_OUTPUT);
        return;
    }
    code = nsm_super_output_fault(&app->super, &app->cfg, out);
    if (code == NSM_FAULT_NONE) code = monitor_step(app, out);
    if (code != NSM_FAULT_NONE) {
        enter_fault(app, code);
        return;
    }
    (void)nsm_tx_send(&app->tx, &app->cnt, &f[0]);
    (void)nsm_tx_send(&app->tx, &app->cnt, &f[1]);
    app->tau_cmd_Nm = out->tau_Nm;
    if (app->state == NSM_APP_HOLD) {
        int still = nsm_abs(out->dx_m.v[0]) < NSM_R(NSM_APP_SETTLE_M) &&
                    nsm_abs(out->dx_m.v[1]) < NSM_R(NSM_APP_SETTLE_M);
        app->settled_ticks = still ? app->settled_ticks + (app->settled_ticks < NSM_APP_SETTLE_TICKS ? 1u : 0u) : 0u;
    }
    advance_segment(app);
}

/* One tick of APPROACH / HOLD / TRACKING / STOPPED. */
static void controlled_tick(nsm_app *app)
{
    const nsm_app_drive *d1 = &app->link.drive[0];
    const nsm_app_drive *d2 = &app->link.drive[1];
    uint32_t age;
    if (supervise_drives(app, 1)) return;
    age = d1->enc_age_ticks > d2->enc_age_ticks ? d1->enc_age_ticks : d2->enc_age_ticks;
    if (age == 0u && d1->enc_fresh && d2->enc_fresh) {
        controlled_step(app);
        return;
    }
    if (age <= app->cfg.feedback_hold_ticks) {
        nsm_tx_send_torque(&app->tx, &app->cnt, &app->tau_cmd_Nm);
        app->cnt.torque_holds++;
    } else {
        send_zero_torque(app);
        app->cnt.torque_zeroed++;
    }
    advance_segment(app);
}

/* ENABLING, before the queued enable frames go out: latch now what this tick would latch anyway
 * (a drive fault; the timeout while enable frames are still queued), so that they are dropped. */
static void enabling_precheck(nsm_app *app)
{
    if (supervise_drives(app, 0)) return;
    if ((app->tx.pending & NSM_TX_ENABLE) != 0u && app->state_ticks >= app->cfg.enable_timeout_ticks)
        enter_fault(app, NSM_FAULT_ENABLE_TIMEOUT);
}

static void enabling_tick(nsm_app *app)
{
    const nsm_app_drive *d1 = &app->link.drive[0];
    const nsm_app_drive *d2 = &app->link.drive[1];
    if (supervise_drives(app, 0)) return;
    if ((app->tx.pending & NSM_TX_ENABLE) == 0u && d1->hb_new && d2->hb_new
        && d1->hb.axis_state == NSM_AXIS_STATE_CLOSED_LOOP_CONTROL
        && d2->hb.axis_state == NSM_AXIS_STATE_CLOSED_LOOP_CONTROL && d1->enc_age_ticks == 0u
        && d2->enc_age_ticks == 0u && d1->enc_fresh && d2->enc_fresh) {
        /* Plan the approach in this tick and control from the next one (the
         * drives hold zero torque for one more tick): planning and the first
         * controller step never share a tick's budget. */
        enter_approach(app);
        send_zero_torque(app);
        return;
    }
    if (app->state_ticks >= app->cfg.enable_timeout_ticks) {
        enter_fault(app, NSM_FAULT_ENABLE_TIMEOUT);
        return;
    }
    /* Feeds the drives' torque watchdog as soon as they reach closed loop. */
    send_zero_torque(app);
}

static void wait_drives_tick(nsm_app *app)
{
    /* Not while Clear_Errors is still queued: the heartbeats must postdate it. */
    if (app->run && (app->tx.pending & NSM_TX_CLEAR) == 0u && nsm_super_drive_ready(&app->cfg, &app->link.drive[0]) &&
        nsm_super_drive_ready(&app->cfg, &app->link.drive[1])) {
        set_state(app, NSM_APP_ENABLING);
        app->tx.pending |= NSM_TX_ENABLE;
        send_zero_torque(app);
    }
}

/* A clear request: leave FAULT once its zero-torque and IDLE/Estop frames are out (not for
 * CONFIG_INVALID); in WAIT_DRIVES, Clear_Errors again; elsewhere ignored. */
static void handle_clear(nsm_app *app)
{
    if (app->state == NSM_APP_FAULT && app->config_ok) {
        /* Leave FAULT only once its zero-torque and IDLE/Estop frames are out. */
        if (app->fault_zero_left == 0u && (app->tx.pending & NSM_TX_SAFE) == 0u) {
            app->clear_seen = app->clear_requests;
            app->fault = NSM_FAULT_NONE;
            app->fault_axis = 0u;
            app->recovering = 1;
            app->tx.pending |= NSM_TX_CLEAR1 | NSM_TX_CLEAR2;
            app->link.drive[0].hb_new = 0u;
            app->link.drive[1].hb_new = 0u;
            nsm_safe_stop(&app->safe);
            set_state(app, NSM_APP_WAIT_DRIVES);
        }
    } else {
        if (app->state == NSM_APP_WAIT_DRIVES) {
            app->tx.pending |= NSM_TX_CLEAR1 | NSM_TX_CLEAR2;
            app->link.drive[0].hb_new = 0u;
            app->link.drive[1].hb_new = 0u;
        }
        app->clear_seen = app->clear_requests;
    }
}

static void handle_requests(nsm_app *app)
{
    uint32_t n = app->overrun_reports - app->overrun_seen;
    app->overrun_seen += n;
    app->cnt.overruns += n;
    if (app->estop_requests != app->estop_seen) {
        app->estop_seen = app->estop_requests;
        enter_fault(app, NSM_FAULT_ESTOP);
    }
    /* bus-off as the health says, or as the HAL said when it refused a frame (since the last tick) */
    if (app->health.bus_off || app->tx.bus_off) enter_fault(app, NSM_FAULT_CAN_BUS_OFF);
    app->tx.bus_off = 0u;
    /* error-passive: the board's frames still go out but the bus is failing; a
     * short burst is tolerated, a persistent one latches a fault */
    if (nsm_super_error_passive_expired(&app->super, &app->cfg, app->health.error_passive))
        enter_fault(app, NSM_FAULT_CAN_ERROR_PASSIVE);
    if (n != 0u) enter_fault(app, NSM_FAULT_TICK_OVERRUN);
    /* a port fault stays: latched again every tick, so no clear can leave it */
    if (app->port_fault != (uint32_t)NSM_FAULT_NONE) enter_fault(app, (nsm_fault)app->port_fault);
    /* a lost configuration too, until a SAVE or LOAD (nsm_board.c) confirms one */
    if (app->cfg_lost) enter_fault(app, NSM_FAULT_CONFIG_LOST);
    if (app->clear_requests != app->clear_seen) handle_clear(app);
}

static void send_status(nsm_app *app)
{
    nsm_can_frame f;
    nsm_proto_status st;
    unsigned i;
    int controlled = app->state == NSM_APP_APPROACH || app->state == NSM_APP_HOLD
                  || app->state == NSM_APP_TRACKING || app->state == NSM_APP_STOPPED;
    st.ctrl_state = (uint8_t)app->state;
    st.fault_code = (uint8_t)app->fault;
    st.ctrl_law = (uint8_t)app->cfg.ctrl.law;
    st.drives_alive = 0u;
    for (i = 0; i < 2u; i++) {
        const nsm_app_drive *d = &app->link.drive[i];
        if (d->hb_seen && d->hb_age_ticks <= app->cfg.heartbeat_timeout_ticks)
            st.drives_alive = (uint8_t)(st.drives_alive | (1u << i));
    }
    st.torque_saturated = controlled ? (uint8_t)(app->out.flags & (NSM_CTRL_SAT_J1 | NSM_CTRL_SAT_J2)) : 0u;
    st.tick_overruns = app->cnt.overruns;
    st.tick_time_max_ns =
        app->cnt.tick_time_max_us > UINT32_MAX / 1000u ? UINT32_MAX : app->cnt.tick_time_max_us * 1000u;
    st.can_tx_errors = app->health.tx_errors;
    st.can_rx_errors = app->health.rx_errors;
    if (nsm_proto_encode_status(&st, &f) == NSM_OK) (void)nsm_tx_send(&app->tx, &app->cnt, &f);
}

static void send_telemetry(nsm_app *app)
{
    nsm_can_frame f;
    nsm_proto_telemetry tm;
    unsigned i;
    for (i = 0; i < 2u; i++) {
        tm.sx_m_s[i] = app->out.sx_m_s.v[i];
        tm.err_m[i] = app->out.dx_m.v[i];
    }
    if (nsm_proto_encode_telemetry(&tm, &f) == NSM_OK) (void)nsm_tx_send(&app->tx, &app->cnt, &f);
}

/* Board_Status on tick 0 of every status period, Board_Telemetry on its phase; after the drive frames. */
static void send_periodic(nsm_app *app)
{
    if (app->status_phase == 0u) send_status(app);
    if (app->telemetry_phase == 0u) send_telemetry(app);
    app->status_phase = app->status_phase + 1u >= app->cfg.status_period_ticks ? 0u : app->status_phase + 1u;
    app->telemetry_phase =
        app->telemetry_phase + 1u >= app->cfg.telemetry_period_ticks ? 0u : app->telemetry_phase + 1u;
}

/* The state's work of this tick (entry_state: the state the tick began in). */
static void run_state(nsm_app *app, nsm_app_state entry_state)
{
    switch (app->state) {
    case NSM_APP_BOOT: set_state(app, NSM_APP_WAIT_DRIVES); break;
    case NSM_APP_WAIT_DRIVES: wait_drives_tick(app); break;
    case NSM_APP_ENABLING: enabling_tick(app); break;
    case NSM_APP_APPROACH:
    case NSM_APP_HOLD:
    case NSM_APP_TRACKING:
    case NSM_APP_STOPPED: controlled_tick(app); break;
    case NSM_APP_FAULT:
        if (entry_state == NSM_APP_FAULT && app->fault_zero_left > 0u) {
            send_zero_torque(app);
            app->fault_zero_left--;
        }
        break;
    default: enter_fault(app, NSM_FAULT_ASSERT); break;
    }
}

/* End of a tick: the fault output, the counters and the tick time (from t0_us), the watchdog. */
static void tick_end(nsm_app *app, uint64_t t0_us)
{
    uint64_t t1;
    uint32_t dt;
    nsm_hal_fault_output(app->state == NSM_APP_FAULT ? 1 : 0);
    app->cnt.ticks++;
    t1 = nsm_hal_time_us();
    dt = t1 - t0_us > (uint64_t)UINT32_MAX ? UINT32_MAX : (uint32_t)(t1 - t0_us);
    app->cnt.tick_time_last_us = dt;
    if (dt > app->cnt.tick_time_max_us) app->cnt.tick_time_max_us = dt;
    nsm_hal_watchdog_refresh();
}

void nsm_app_tick(nsm_app *app)
{
    nsm_app_tick_control(app);
    nsm_app_tick_housekeeping(app);
}

void nsm_app_tick_control(nsm_app *app)
{
    uint32_t carried;
    int flushed;
    nsm_app_state entry_state;
    if (app == NULL) return;
    app->tick_t0_us = nsm_hal_time_us();
    nsm_link_tick_begin(&app->link);
    app->ticks_since_step = sat_inc(app->ticks_since_step);
    app->state_ticks = sat_inc(app->state_ticks);
    nsm_link_drain(&app->link, &app->cnt);
    nsm_hal_can_health(&app->health);
    /* before carried: a re-send goes out in this tick */
    if (app->state == NSM_APP_FAULT) confirm_safe_state(app);
    carried = app->tx.pending;
    entry_state = app->state;
    nsm_tx_begin_tick(&app->tx, app->cfg.tx_frames_per_tick);
    /* Requests and bus faults first: a fault drops queued enable frames before they can go out. */
    handle_requests(app);
    /* Without a controller output to protect (ENABLING, FAULT), queued commands
     * (mode, closed loop, IDLE, Estop) go first; the zero-torque frames take what
     * is left of the tick's budget. */
    if (app->state == NSM_APP_ENABLING) enabling_precheck(app);
    flushed = app->state == NSM_APP_ENABLING || app->state == NSM_APP_FAULT;
    if (flushed) flush_pending(app, carried);
    run_state(app, entry_state);
    /* otherwise after this tick's torque frames */
    if (!flushed) flush_pending(app, carried);
}

void nsm_app_tick_housekeeping(nsm_app *app)
{
    if (app == NULL) return;
    /* board protocol replies: after the drive frames, before status and telemetry */
    nsm_board_handle(app);
    send_periodic(app);
    prepare_reference(app);
    tick_end(app, app->tick_t0_us);
}

static int at_rest(const nsm_app *app)
{
    return app->state == NSM_APP_BOOT || app->state == NSM_APP_FAULT ||
           (app->state == NSM_APP_WAIT_DRIVES && !app->run);
}

int nsm_app_reconfigure(nsm_app *app, const nsm_app_config *cfg)
{
    nsm_traj tr;
    nsm_path_limits plim;
    nsm_path_reason why;
    if (app == NULL || cfg == NULL) return NSM_ERR_ARG;
    if (!at_rest(app)) return NSM_ERR_STATE;
    if (nsm_app_config_check_unscanned(cfg, &tr, &plim, &why) != NSM_OK) return NSM_ERR_CONFIG;
    if (cfg->user_path.type == NSM_PATH_DEFAULT) return nsm_app_reconfigure_scanned(app, cfg, NULL);
    if (nsm_path_check(&tr, &plim) != NSM_PATH_OK) return NSM_ERR_CONFIG;
    return nsm_app_reconfigure_scanned(app, cfg, &tr);
}

int nsm_app_reconfigure_scanned(nsm_app *app, const nsm_app_config *cfg, const nsm_traj *path)
{
    nsm_ctrl ctrl;
    nsm_ctrl_config cc;
    nsm_link_limits lim;
    nsm_traj tr;
    nsm_path_limits plim;
    nsm_path_reason why;
    if (app == NULL || cfg == NULL) return NSM_ERR_ARG;
    if (!at_rest(app)) return NSM_ERR_STATE;
    cc = cfg->ctrl;
    cc.drive_vel_bw_rad_s = cfg->vel_est_bw_rad_s;
    if (nsm_app_config_check_unscanned(cfg, &tr, &plim, &why) != NSM_OK || nsm_ctrl_init(&ctrl, &cc) != NSM_OK ||
        cfg->tick_us == 0u || (cfg->user_path.type != NSM_PATH_DEFAULT && path == NULL))
        return NSM_ERR_CONFIG;
    app->cfg = *cfg;
    app->cfg.ctrl = cc;
    /* a user path replaces the configured one (as at nsm_app_init) */
    if (path != NULL && cfg->user_path.type != NSM_PATH_DEFAULT) app->cfg.path = *path;
    cfg = &app->cfg;
    app->ctrl = ctrl;
    link_limits(cfg, &lim);
    app->link.lim = lim;
    nsm_traj_start(&cfg->path, &app->path_start_m);
    nsm_ctrl_prepare_dt(&app->ctrl, cfg->tick_us);
    nsm_super_init(&app->super, cfg);
    nsm_loopmon_init(&app->mon, &cfg->mon, nsm_acc_to_real(nsm_acc_from_us(cfg->tick_us)),
                     cfg->ctrl.tau_max_Nm);
    app->approach_ticks = div_ceil_u64(cfg->approach_us, cfg->tick_us);
    app->hold_ticks = div_ceil_u64(cfg->hold_us, cfg->tick_us);
    app->track_ticks = div_ceil_u64((uint64_t)cfg->laps * cfg->path.duration_us, cfg->tick_us);
    app->config_ok = 1;
    return NSM_OK;
}

int nsm_app_start(nsm_app *app)
{
    if (app == NULL) return NSM_ERR_ARG;
    if (app->state == NSM_APP_FAULT || app->run) return NSM_ERR_STATE;
    app->run = 1;
    return NSM_OK;
}

int nsm_app_stop(nsm_app *app)
{
    if (app == NULL) return NSM_ERR_ARG;
    app->run = 0;
    if (app->state == NSM_APP_ENABLING || app->state == NSM_APP_APPROACH || app->state == NSM_APP_HOLD ||
        app->state == NSM_APP_TRACKING || app->state == NSM_APP_STOPPED) {
        app->tx.pending &= ~(uint32_t)NSM_TX_ENABLE;
        app->tx.pending |= NSM_TX_IDLE1 | NSM_TX_IDLE2;
        send_zero_torque(app);
        app->link.drive[0].hb_new = 0u;
        app->link.drive[1].hb_new = 0u;
        set_state(app, NSM_APP_WAIT_DRIVES);
    }
    return NSM_OK;
}

void nsm_app_report_overrun(nsm_app *app)
{
    if (app != NULL) app->overrun_reports++;
}

void nsm_app_report_port_fault(nsm_app *app, nsm_fault code)
{
    if (app != NULL && code != NSM_FAULT_NONE) app->port_fault = (uint32_t)code;
}

void nsm_app_request_estop(nsm_app *app)
{
    if (app != NULL) app->estop_requests++;
}

void nsm_app_clear_faults(nsm_app *app)
{
    if (app != NULL) app->clear_requests++;
}

nsm_app_state nsm_app_get_state(const nsm_app *app) { return app->state; }

nsm_fault nsm_app_get_fault(const nsm_app *app) { return app->fault; }

uint8_t nsm_app_get_fault_axis(const nsm_app *app) { return app->fault_axis; }

const nsm_ctrl_out *nsm_app_last_output(const nsm_app *app) { return &app->out; }

const nsm_traj_sample *nsm_app_last_reference(const nsm_app *app) { return &app->ref; }

nsm_vec2 nsm_app_torque_cmd(const nsm_app *app) { return app->tau_cmd_Nm; }

const nsm_app_counters *nsm_app_get_counters(const nsm_app *app) { return &app->cnt; }

const nsm_app_drive *nsm_app_get_drive(const nsm_app *app, uint8_t axis)
{
    if (app == NULL || axis < 1u || axis > 2u) return NULL;
    return &app->link.drive[axis - 1u];
}

const char *nsm_app_state_name(nsm_app_state s)
{
    switch (s) {
    case NSM_APP_BOOT: return "BOOT";
    case NSM_APP_WAIT_DRIVES: return "WAIT_DRIVES";
    case NSM_APP_ENABLING: return "ENABLING";
    case NSM_APP_APPROACH: return "APPROACH";
    case NSM_APP_TRACKING: return "TRACKING";
    case NSM_APP_HOLD: return "HOLD";
    case NSM_APP_FAULT: return "FAULT";
    case NSM_APP_STOPPED: return "STOPPED";
    default: return "?";
    }
}

const char *nsm_app_fault_name(nsm_fault f)
{
    /* index = code (nsm_err.h; the DBC's Fault_Code value table, checked by tests) */
    static const char *const names[] = {"NONE",
                                        "FEEDBACK_TIMEOUT",
                                        "FEEDBACK_STALE",
                                        "BAD_MEASUREMENT",
                                        "NONFINITE_OUTPUT",
                                        "DRIVE_ERROR",
                                        "DRIVE_LEFT_CLOSED_LOOP",
                                        "ENABLE_TIMEOUT",
                                        "JOINT_LIMIT",
                                        "WORKSPACE_LIMIT",
                                        "SINGULARITY",
                                        "TICK_OVERRUN",
                                        "CAN_BUS_OFF",
                                        "CAN_ERROR_PASSIVE",
                                        "ESTOP",
                                        "ASSERT",
                                        "CONFIG_INVALID",
                                        "HEARTBEAT_TIMEOUT",
                                        "OVERSPEED",
                                        "TRACKING_ERROR",
                                        "TORQUE_SATURATION",
                                        "OSCILLATION",
                                        "TRACKING_DIVERGED",
                                        "SAFE_STATE_UNCONFIRMED",
                                        "HSE_NOT_READY",
                                        "GRAVITY_LIMIT",
                                        "CONFIG_LOST"};
    unsigned i = (unsigned)f;
    return i < sizeof names / sizeof names[0] ? names[i] : "?";
}
