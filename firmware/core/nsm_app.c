/**
 * @file nsm_app.c
 * The firmware application tick. See nsm_app.h and docs/protocol.md.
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

#define AGE_MAX UINT32_MAX
/* Least step per tick (rad) at which a repeated encoder frame is a replay. */
#define REPLAY_MIN_STEP_RAD NSM_R(5e-5)

/* Queued command frames; bit order is send order. */
enum {
    P_IDLE1 = 1u << 0,
    P_IDLE2 = 1u << 1,
    P_ESTOP1 = 1u << 2,
    P_ESTOP2 = 1u << 3,
    P_CLEAR1 = 1u << 4,
    P_CLEAR2 = 1u << 5,
    P_MODE1 = 1u << 6,
    P_MODE2 = 1u << 7,
    P_CLOSED1 = 1u << 8,
    P_CLOSED2 = 1u << 9,
    P_COUNT = 10
};
#define P_ENABLE (P_MODE1 | P_MODE2 | P_CLOSED1 | P_CLOSED2)
#define P_SAFE (P_IDLE1 | P_IDLE2 | P_ESTOP1 | P_ESTOP2)

static uint32_t sat_inc(uint32_t v) { return v == AGE_MAX ? v : v + 1u; }

/* Only at init: 64-bit division is a library call on Cortex-M. */
static uint64_t div_ceil_u64(uint64_t a, uint64_t b) { return a / b + (a % b != 0u ? 1u : 0u); }

void nsm_app_default_config(nsm_app_config *cfg)
{
    if (cfg == NULL) return;
    memset(cfg, 0, sizeof *cfg);
    (void)nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg->ctrl);
    nsm_traj_paper_circle(&cfg->path);
    cfg->start_offset_m.v[0] = 0;
    cfg->start_offset_m.v[1] = 0;
    cfg->approach_us = 2000000u;
    cfg->hold_us = 500000u;
    cfg->laps = 0u;
    cfg->reset_weights_at_tracking = 0;
    cfg->tick_us = 1000u;
    cfg->heartbeat_timeout_ticks = 50u;
    cfg->feedback_timeout_ticks = 3u;
    cfg->feedback_hold_ticks = 1u;
    cfg->enable_timeout_ticks = 500u;
    cfg->status_period_ticks = 10u;
    cfg->telemetry_period_ticks = 2u;
    cfg->tx_frames_per_tick = 3u;
    cfg->error_passive_ticks = 100u;
    cfg->max_jump_rad = NSM_R(0.002);
    cfg->qd_max_rad_s = NSM_R(10.0);
    cfg->max_dqd_rad_s = NSM_R(1.0);
    cfg->track_err_max_m = NSM_R(0.15);
    cfg->track_err_ticks = 200u;
    cfg->q_min_rad[0] = NSM_R(-3.1);
    cfg->q_max_rad[0] = NSM_R(3.1);
    cfg->q_min_rad[1] = NSM_R(-3.0);
    cfg->q_max_rad[1] = NSM_R(3.0);
    cfg->r_min_m = NSM_R(0.2);
    cfg->r_max_m = NSM_R(0.82);
}

static int config_valid(const nsm_app_config *c)
{
    unsigned i;
    if (c->tick_us == 0u || c->approach_us == 0u) return 0;
    if (c->heartbeat_timeout_ticks == 0u || c->feedback_timeout_ticks == 0u || c->enable_timeout_ticks == 0u)
        return 0;
    if (c->feedback_hold_ticks >= c->feedback_timeout_ticks || c->feedback_timeout_ticks >= AGE_MAX - 1u) return 0;
    if (c->status_period_ticks == 0u || c->telemetry_period_ticks == 0u) return 0;
    if (c->tx_frames_per_tick < 2u) return 0; /* both torque frames must fit in every tick */
    if (c->error_passive_ticks == 0u || !nsm_is_finite(c->max_jump_rad) || !(c->max_jump_rad > 0)) return 0;
    if (!nsm_is_finite(c->qd_max_rad_s) || !(c->qd_max_rad_s > 0)) return 0;
    if (!nsm_is_finite(c->max_dqd_rad_s) || !(c->max_dqd_rad_s > 0)) return 0;
    if (!nsm_is_finite(c->track_err_max_m) || c->track_err_max_m < 0 || c->track_err_max_m > NSM_R(10.0)) return 0;
    if (c->path.kind != NSM_TRAJ_HOLD && c->path.kind != NSM_TRAJ_MOVE && c->path.kind != NSM_TRAJ_CIRCLE) return 0;
    if (c->laps > 0u && c->path.duration_us == 0u) return 0;
    if (c->reset_weights_at_tracking != 0 && c->reset_weights_at_tracking != 1) return 0;
    for (i = 0; i < 2u; i++) {
        if (!nsm_is_finite(c->q_min_rad[i]) || !nsm_is_finite(c->q_max_rad[i])) return 0;
        if (!(c->q_min_rad[i] < c->q_max_rad[i])) return 0;
        if (!nsm_is_finite(c->start_offset_m.v[i])) return 0;
        if (c->ctrl.tau_max_Nm[i] > nsm_from_int(NSM_PROTO_TORQUE_MAX_NM)) return 0; /* not sendable */
    }
    if (!nsm_is_finite(c->r_min_m) || !nsm_is_finite(c->r_max_m)) return 0;
    if (!(c->r_min_m >= 0 && c->r_min_m < c->r_max_m)) return 0;
    return 1;
}

static void set_state(nsm_app *app, nsm_app_state s)
{
    app->state = s;
    app->state_ticks = 0u;
}

int nsm_app_init(nsm_app *app, const nsm_app_config *cfg)
{
    unsigned i;
    int ok;
    if (app == NULL || cfg == NULL) return NSM_ERR_ARG;
    memset(app, 0, sizeof *app);
    app->cfg = *cfg;
    app->tick_s = nsm_acc_to_real(nsm_acc_from_us(cfg->tick_us));
    app->late_steps_max =
        nsm_from_int((int32_t)(cfg->feedback_timeout_ticks < 99u ? cfg->feedback_timeout_ticks + 1u : 100u));
    ok = config_valid(cfg) && nsm_ctrl_init(&app->ctrl, &cfg->ctrl) == NSM_OK;
    for (i = 0; i < 2u; i++) {
        app->drive[i].hb_age_ticks = AGE_MAX;
        app->drive[i].enc_age_ticks = AGE_MAX;
    }
    if (ok) {
        /* once, not in the tick that enters APPROACH */
        nsm_traj_start(&cfg->path, &app->path_start_m);
        nsm_ctrl_prepare_dt(&app->ctrl, cfg->tick_us);
    }
    app->track_err2_max = nsm_mul(cfg->track_err_max_m, cfg->track_err_max_m);
    app->r2_min = nsm_mul(cfg->r_min_m, cfg->r_min_m);
    app->r2_max = nsm_mul(cfg->r_max_m, cfg->r_max_m);
    /* Status on tick 0, 10, ...; telemetry on the odd ticks, so the two never share a tick. */
    app->status_phase = 0u;
    app->telemetry_phase = cfg->telemetry_period_ticks > 1u ? 1u : 0u;
    app->config_ok = ok;
    if (cfg->tick_us > 0u) {
        app->approach_ticks = div_ceil_u64(cfg->approach_us, cfg->tick_us);
        app->hold_ticks = div_ceil_u64(cfg->hold_us, cfg->tick_us);
        app->track_ticks = div_ceil_u64((uint64_t)cfg->laps * cfg->path.duration_us, cfg->tick_us);
    }
    if (!ok) {
        /* Latched until re-init; the first ticks send zero torque and IDLE like any fault, which
         * needs a budget of both frames per tick whatever the rejected configuration says. */
        if (app->cfg.tx_frames_per_tick < 2u) app->cfg.tx_frames_per_tick = 2u;
        app->state = NSM_APP_FAULT;
        app->fault = NSM_FAULT_CONFIG_INVALID;
        app->fault_zero_left = NSM_APP_FAULT_ZERO_TORQUE_TICKS;
        app->pending = P_IDLE1 | P_IDLE2;
        return NSM_ERR_CONFIG;
    }
    set_state(app, NSM_APP_BOOT);
    return NSM_OK;
}

/* ---- sending ---- */

/* Hand one frame to the HAL within the tick's budget. The callers' order is the
 * priority: torque frames (at most 2 per tick) first, then queued commands,
 * then the board's status and telemetry. */
static int send(nsm_app *app, const nsm_can_frame *f)
{
    if (app->tx_left == 0u) {
        app->cnt.tx_deferred++;
        return -1;
    }
    app->tx_left--;
    if (nsm_hal_can_send(f) < 0) {
        app->cnt.tx_failed++;
        return -1;
    }
    app->cnt.tx_frames++;
    return 0;
}

static void send_zero_torque(nsm_app *app)
{
    nsm_can_frame f;
    uint8_t ax;
    for (ax = 1u; ax <= 2u; ax++) {
        if (nsm_proto_encode_torque(ax, 0, &f) == NSM_OK) (void)send(app, &f);
    }
    app->tau_cmd_Nm.v[0] = 0;
    app->tau_cmd_Nm.v[1] = 0;
}

static int build_pending(uint32_t bit, nsm_can_frame *f)
{
    switch (bit) {
    case P_IDLE1: return nsm_proto_encode_set_axis_state(1u, NSM_AXIS_STATE_IDLE, f);
    case P_IDLE2: return nsm_proto_encode_set_axis_state(2u, NSM_AXIS_STATE_IDLE, f);
    case P_ESTOP1: return nsm_proto_encode_estop(1u, f);
    case P_ESTOP2: return nsm_proto_encode_estop(2u, f);
    case P_CLEAR1: return nsm_proto_encode_clear_errors(1u, 0u, f);
    case P_CLEAR2: return nsm_proto_encode_clear_errors(2u, 0u, f);
    case P_MODE1: return nsm_proto_encode_controller_mode(1u, NSM_CONTROL_MODE_TORQUE, NSM_INPUT_MODE_PASSTHROUGH, f);
    case P_MODE2: return nsm_proto_encode_controller_mode(2u, NSM_CONTROL_MODE_TORQUE, NSM_INPUT_MODE_PASSTHROUGH, f);
    case P_CLOSED1: return nsm_proto_encode_set_axis_state(1u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, f);
    case P_CLOSED2: return nsm_proto_encode_set_axis_state(2u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, f);
    default: return NSM_ERR_ARG;
    }
}

/* Send queued command frames in bit order, at most NSM_APP_CMD_FRAMES_PER_TICK,
 * only those queued on an earlier tick (carried) and not dropped since; stop at
 * the first refusal so that the order (mode before closed loop) holds. */
static void flush_pending(nsm_app *app, uint32_t carried)
{
    unsigned sent = 0u;
    unsigned b;
    for (b = 0; b < (unsigned)P_COUNT && sent < NSM_APP_CMD_FRAMES_PER_TICK; b++) {
        uint32_t bit = 1u << b;
        nsm_can_frame f;
        if ((app->pending & carried & bit) == 0u) continue;
        if (build_pending(bit, &f) != NSM_OK) {
            app->pending &= ~bit;
            continue;
        }
        if (send(app, &f) != 0) break;
        app->pending &= ~bit;
        sent++;
        /* Heartbeats received so far predate this command: wait for one that reflects it. */
        if (bit & (P_CLEAR1 | P_CLOSED1 | P_IDLE1)) app->drive[0].hb_new = 0u;
        if (bit & (P_CLEAR2 | P_CLOSED2 | P_IDLE2)) app->drive[1].hb_new = 0u;
    }
}

/* ---- faults ---- */

static void enter_fault(nsm_app *app, nsm_fault code)
{
    /* Only a clear requested while this fault is latched may clear it: drop any request from before
     * it, or taken in the same tick as the event that latched it. */
    app->clear_seen = app->clear_requests;
    if (app->state == NSM_APP_FAULT) {
        if (code == NSM_FAULT_ESTOP) app->pending |= P_ESTOP1 | P_ESTOP2;
        return;
    }
    set_state(app, NSM_APP_FAULT);
    app->fault = code;
    app->pending &= ~(uint32_t)(P_ENABLE | P_CLEAR1 | P_CLEAR2);
    app->pending |= P_IDLE1 | P_IDLE2;
    if (code == NSM_FAULT_ESTOP) app->pending |= P_ESTOP1 | P_ESTOP2;
    send_zero_torque(app);
    app->fault_zero_left = NSM_APP_FAULT_ZERO_TORQUE_TICKS - 1u;
}

static void fault_axis(nsm_app *app, nsm_fault code, unsigned idx)
{
    if (app->state != NSM_APP_FAULT) app->fault_axis = (uint8_t)(idx + 1u);
    enter_fault(app, code);
}

/* ---- receiving ---- */

/* Checks of a decoded encoder sample of drive d (axis ax) against the one in use: 1 if it is new
 * and plausible (to be used), 0 if not (counted; enc_bad / enc_overspeed / enc_beyond_limit set
 * where a fault must follow). */
static int sample_is_new_and_plausible(nsm_app *app, nsm_app_drive *d, uint8_t ax, const nsm_can_frame *f,
                                       const nsm_proto_encoder *e)
{
    /* The protocol has no sequence counter. A bit-identical repeat of the
     * previous sample while the joint moves cannot be a new measurement
     * (a replay or a duplicate): it does not count as fresh, so the hold,
     * zero-torque and timeout rules apply to it. "Moves" means more than
     * 50 urad per tick by its own velocity (0.05 rad/s; the circle needs
     * 0.3-0.8): below that a coarse sender (a Q15.16 angle is 15 urad)
     * may legitimately repeat a frame. */
    if (d->enc_seen && nsm_abs(nsm_mul(e->vel_rad_s, app->tick_s)) > REPLAY_MIN_STEP_RAD
        && memcmp(f->data, d->enc_raw, sizeof d->enc_raw) == 0) {
        d->enc_replays++;
        app->cnt.rx_replayed++;
        return 0;
    }
    /* Up to the age at which the missing samples latch FEEDBACK_TIMEOUT (an
     * older sample accepted then would hide the timeout). */
    if (d->enc_seen && d->enc_age_ticks <= app->cfg.feedback_timeout_ticks + 1u) {
        nsm_real dq = nsm_acc_to_real(nsm_acc_sub(e->pos_rad, d->enc.pos_rad));
        nsm_real step = nsm_mul(d->enc.vel_rad_s, app->tick_s); /* expected advance per tick, rad */
        nsm_real half = nsm_abs(step) / 2;
        /* Order: a drive sends one sample per tick, so a newer sample is about
         * one step (or, after lost frames, a few steps) ahead of the one in use
         * along the motion, and an older one (a late duplicate, a delayed frame
         * overtaken by the next) at least a step behind. Behind by more than
         * half a step: older than the one in use, not used (stale). Only while
         * the velocity is about steady (the two samples' velocities within half
         * of it): under a hard acceleration the drive's velocity estimate lags
         * the motion, and a new sample can fall behind the lagging prediction. */
        nsm_real behind = step > 0 ? nsm_neg(dq) : dq; /* rad, > 0: behind along the motion */
        if (nsm_abs(step) > REPLAY_MIN_STEP_RAD
            && nsm_abs(nsm_sub(e->vel_rad_s, d->enc.vel_rad_s)) < nsm_abs(d->enc.vel_rad_s) / 2
            && behind > half) {
            /* Further behind than the oldest sample the timeout lets be late, or the
             * second different sample in a row behind the one in use (the stream
             * contradicts that sample: a corrupted one the plausibility check let
             * through): not a late frame. A repeat of the same older frame stays
             * stale. */
            if (behind > nsm_add(nsm_mul(app->late_steps_max, nsm_abs(step)), app->cfg.max_jump_rad)
                || (d->ooo_run > 0u && memcmp(f->data, d->ooo_raw, sizeof d->ooo_raw) != 0)) {
                d->enc_bad = 1u;
                app->cnt.rx_implausible++;
                return 0;
            }
            /* A late sample is not used, but it still shows where the joint was. */
            nsm_real q_late = nsm_acc_to_real(e->pos_rad);
            if (q_late < app->cfg.q_min_rad[ax - 1u] || q_late > app->cfg.q_max_rad[ax - 1u])
                d->enc_beyond_limit = 1u;
            memcpy(d->ooo_raw, f->data, sizeof d->ooo_raw);
            d->ooo_run = 1u;
            d->enc_replays++;
            app->cnt.rx_out_of_order++;
            return 0;
        }
        /* Plausibility, only between samples at most one tick apart (frames
         * carry no timestamp; after a gap the time between them is unknown):
         * the jump against what the previous velocity allows (a flipped bit, a
         * mixed-up drive), and the change of velocity against what the torque
         * limits allow. */
        if (d->enc_age_ticks <= 1u
            && (nsm_abs(nsm_sub(dq, step)) > app->cfg.max_jump_rad
                || nsm_abs(nsm_sub(e->vel_rad_s, d->enc.vel_rad_s)) > app->cfg.max_dqd_rad_s)) {
            d->enc_bad = 1u;
            app->cnt.rx_implausible++;
            return 0;
        }
    }
    /* Speed limit: a plausible sample of a joint faster than the arm may go
     * (a runaway; or, after a gap, a wrong velocity the checks above could not
     * compare): OVERSPEED. */
    if (nsm_abs(e->vel_rad_s) > app->cfg.qd_max_rad_s) {
        d->enc_overspeed = 1u;
        return 0;
    }
    return 1;
}

static void drain(nsm_app *app)
{
    unsigned n;
    for (n = 0; n < NSM_APP_RX_MAX_PER_TICK; n++) {
        nsm_can_frame f;
        nsm_proto_addr a;
        uint8_t ax = 0u;
        if (nsm_hal_can_recv(&f) != 1) break;
        app->cnt.rx_frames++;
        if (nsm_proto_classify(f.id, &a) != NSM_OK) {
            app->cnt.rx_unknown++;
            continue;
        }
        if ((int)f.dlc != nsm_proto_expected_dlc(&a)) {
            app->cnt.rx_malformed++;
            continue;
        }
        if (a.axis == NSM_PROTO_AXIS_BOARD) {
            app->cnt.rx_ignored++;
            continue;
        }
        if (a.cmd == NSM_CMD_HEARTBEAT) {
            nsm_proto_heartbeat hb;
            if (nsm_proto_decode_heartbeat(&f, &ax, &hb) != NSM_OK) {
                app->cnt.rx_malformed++;
                continue;
            }
            app->drive[ax - 1u].hb = hb;
            app->drive[ax - 1u].hb_age_ticks = 0u;
            app->drive[ax - 1u].hb_seen = 1u;
            app->drive[ax - 1u].hb_new = 1u;
        } else if (a.cmd == NSM_CMD_GET_ENCODER_ESTIMATES) {
            nsm_proto_encoder e;
            int rc = nsm_proto_decode_encoder(&f, &ax, &e);
            if (rc == NSM_ERR_VALUE) {
                app->drive[a.axis - 1u].enc_bad = 1u;
                app->cnt.rx_bad_value++;
                continue;
            }
            if (rc != NSM_OK) {
                app->cnt.rx_malformed++;
                continue;
            }
            nsm_app_drive *d = &app->drive[ax - 1u];
            if (!sample_is_new_and_plausible(app, d, ax, &f, &e)) continue;
            d->enc = e;
            memcpy(d->enc_raw, f.data, sizeof d->enc_raw);
            d->enc_age_ticks = 0u;
            d->enc_seen = 1u;
            d->enc_fresh = 1u;
            d->enc_replays = 0u;
            d->ooo_run = 0u;
        } else {
            app->cnt.rx_ignored++;
        }
    }
}

/* ---- segments ---- */

static void start_segment(nsm_app *app, uint64_t end_ticks)
{
    app->seg_ticks = 0u;
    app->seg_end_ticks = end_ticks;
}

/* The approach starts where the arm is and as fast as it moves (after a fault the drives were
 * IDLE and the arm coasts): the move's start velocity is J(q) qd with the nominal geometry, so
 * the reference does not ask a moving arm to stop at once. */
static void enter_approach(nsm_app *app)
{
    nsm_wvec2 q;
    nsm_wvec2 xw;
    nsm_vec2 x0, qd, v0;
    nsm_trig t;
    nsm_mat2 j;
    q.v[0] = app->drive[0].enc.pos_rad;
    q.v[1] = app->drive[1].enc.pos_rad;
    qd.v[0] = app->drive[0].enc.vel_rad_s;
    qd.v[1] = app->drive[1].enc.vel_rad_s;
    nsm_kin_trig(&q, &t);
    nsm_kin_fk(&app->cfg.ctrl.geom_nominal, &t, &xw);
    nsm_kin_jacobian(&app->cfg.ctrl.geom_nominal, &t, &j);
    nsm_mat2_mul_vec(&j, &qd, &v0);
    x0.v[0] = nsm_acc_to_real(xw.v[0]);
    x0.v[1] = nsm_acc_to_real(xw.v[1]);
    app->target_m.v[0] = nsm_add(app->path_start_m.v[0], app->cfg.start_offset_m.v[0]);
    app->target_m.v[1] = nsm_add(app->path_start_m.v[1], app->cfg.start_offset_m.v[1]);
    nsm_traj_move_from(&app->seg, &x0, &v0, &app->target_m, app->cfg.approach_us);
    nsm_ctrl_reset(&app->ctrl);
    app->ticks_since_step = 0u; /* the next tick's step is one tick after this */
    start_segment(app, app->approach_ticks);
    app->track_err_age = 0u;
    set_state(app, NSM_APP_APPROACH);
}

static void enter_tracking(nsm_app *app)
{
    app->seg = app->cfg.path;
    if (app->cfg.reset_weights_at_tracking) nsm_ctrl_reset(&app->ctrl);
    else nsm_ctrl_restart(&app->ctrl);
    start_segment(app, app->track_ticks);
    set_state(app, NSM_APP_TRACKING);
}

static void enter_hold_or_tracking(nsm_app *app)
{
    if (app->cfg.hold_us == 0u) {
        enter_tracking(app);
        return;
    }
    nsm_traj_hold(&app->seg, &app->target_m);
    start_segment(app, app->hold_ticks);
    set_state(app, NSM_APP_HOLD);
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
    start_segment(app, 0u);
    set_state(app, NSM_APP_STOPPED);
}

static void advance_segment(nsm_app *app)
{
    app->seg_ticks++;
    if (app->seg_end_ticks == 0u || app->seg_ticks < app->seg_end_ticks) return;
    switch (app->state) {
    case NSM_APP_APPROACH: enter_hold_or_tracking(app); break;
    case NSM_APP_HOLD: enter_tracking(app); break;
    case NSM_APP_TRACKING: enter_stopped(app); break;
    default: break;
    }
}

/* ---- supervision and control ---- */

static int drive_ok_for_enable(const nsm_app *app, unsigned i)
{
    const nsm_app_drive *d = &app->drive[i];
    return d->hb_new && d->hb_age_ticks <= app->cfg.heartbeat_timeout_ticks && d->hb.axis_error == 0u
        && d->enc_seen && d->enc_age_ticks <= app->cfg.feedback_timeout_ticks;
}

static int joint_ok(const nsm_app *app, unsigned i)
{
    nsm_real q = nsm_acc_to_real(app->drive[i].enc.pos_rad);
    return q >= app->cfg.q_min_rad[i] && q <= app->cfg.q_max_rad[i];
}

/* Faults common to ENABLING and the controlled states; returns 1 if one latched. */
static int supervise_drives(nsm_app *app, int controlled)
{
    unsigned i;
    for (i = 0; i < 2u; i++) {
        const nsm_app_drive *d = &app->drive[i];
        if (d->hb_age_ticks > app->cfg.heartbeat_timeout_ticks) fault_axis(app, NSM_FAULT_HEARTBEAT_TIMEOUT, i);
        else if (d->hb.axis_error != 0u) fault_axis(app, NSM_FAULT_DRIVE_ERROR, i);
        else if (controlled && d->hb.axis_state != NSM_AXIS_STATE_CLOSED_LOOP_CONTROL)
            fault_axis(app, NSM_FAULT_DRIVE_LEFT_CLOSED_LOOP, i);
        else if (d->enc_bad) fault_axis(app, NSM_FAULT_BAD_MEASUREMENT, i);
        else if (d->enc_overspeed) fault_axis(app, NSM_FAULT_OVERSPEED, i);
        else if (controlled && d->enc_beyond_limit) fault_axis(app, NSM_FAULT_JOINT_LIMIT, i);
        else if (controlled && d->enc_age_ticks > app->cfg.feedback_timeout_ticks)
            fault_axis(app, d->enc_replays > 0u ? NSM_FAULT_FEEDBACK_STALE : NSM_FAULT_FEEDBACK_TIMEOUT, i);
        else if (controlled && d->enc_age_ticks == 0u && !joint_ok(app, i))
            fault_axis(app, NSM_FAULT_JOINT_LIMIT, i); /* every new sample, also on hold ticks */
        if (app->state == NSM_APP_FAULT) return 1;
    }
    return 0;
}

static int output_ok(const nsm_app *app, const nsm_vec2 *tau)
{
    unsigned i;
    for (i = 0; i < 2u; i++) {
        if (!nsm_is_finite(tau->v[i])) return 0;
        if (nsm_abs(tau->v[i]) > app->cfg.ctrl.tau_max_Nm[i]) return 0;
    }
    return 1;
}

/* Supervisor of a diverging loop (a limit cycle at the torque limits stays inside the workspace):
 * 1 once |X - X_d| has been above track_err_max_m for more than track_err_ticks steps in a row. */
static int tracking_error_too_long(nsm_app *app, const nsm_vec2 *dx_m)
{
    nsm_real e2;
    if (app->cfg.track_err_max_m == 0) return 0;
    e2 = nsm_add(nsm_mul(dx_m->v[0], dx_m->v[0]), nsm_mul(dx_m->v[1], dx_m->v[1]));
    app->track_err_age = e2 > app->track_err2_max ? sat_inc(app->track_err_age) : 0u;
    return app->track_err_age > app->cfg.track_err_ticks;
}

/* One tick of APPROACH / HOLD / TRACKING / STOPPED. */
static void controlled_tick(nsm_app *app)
{
    nsm_app_drive *d1 = &app->drive[0];
    nsm_app_drive *d2 = &app->drive[1];
    uint32_t age;
    if (supervise_drives(app, 1)) return;
    age = d1->enc_age_ticks > d2->enc_age_ticks ? d1->enc_age_ticks : d2->enc_age_ticks;
    if (age == 0u && d1->enc_fresh && d2->enc_fresh) {
        nsm_meas m;
        const nsm_ctrl_out *out = &app->out;
        nsm_can_frame f[2];
        nsm_real r2;
        unsigned i;
        int rc;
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
        nsm_traj_eval(&app->seg, app->seg_ticks * (uint64_t)app->cfg.tick_us, &app->ref);
        rc = nsm_ctrl_step(&app->ctrl, &m, &app->ref, app->ticks_since_step * app->cfg.tick_us, &app->out);
        app->ticks_since_step = 0u;
        app->cnt.ctrl_steps++;
        if (rc == NSM_ERR_SINGULAR) {
            enter_fault(app, NSM_FAULT_SINGULARITY);
            return;
        }
        if (rc != NSM_OK) {
            enter_fault(app, NSM_FAULT_ASSERT);
            return;
        }
        /* Encode both before sending either: a torque that fails its checks is never sent. */
        if (!output_ok(app, &out->tau_Nm) || nsm_proto_encode_torque(1u, out->tau_Nm.v[0], &f[0]) != NSM_OK
            || nsm_proto_encode_torque(2u, out->tau_Nm.v[1], &f[1]) != NSM_OK) {
            enter_fault(app, NSM_FAULT_NONFINITE_OUTPUT);
            return;
        }
        r2 = nsm_add(nsm_mul(out->x_m.v[0], out->x_m.v[0]), nsm_mul(out->x_m.v[1], out->x_m.v[1]));
        if (!(r2 >= app->r2_min && r2 <= app->r2_max)) {
            enter_fault(app, NSM_FAULT_WORKSPACE_LIMIT);
            return;
        }
        if (tracking_error_too_long(app, &out->dx_m)) {
            enter_fault(app, NSM_FAULT_TRACKING_ERROR);
            return;
        }
        (void)send(app, &f[0]);
        (void)send(app, &f[1]);
        app->tau_cmd_Nm = out->tau_Nm;
    } else if (age <= app->cfg.feedback_hold_ticks) {
        nsm_can_frame f;
        uint8_t ax;
        for (ax = 1u; ax <= 2u; ax++) {
            if (nsm_proto_encode_torque(ax, app->tau_cmd_Nm.v[ax - 1u], &f) == NSM_OK) (void)send(app, &f);
        }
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
    if ((app->pending & P_ENABLE) != 0u && app->state_ticks >= app->cfg.enable_timeout_ticks)
        enter_fault(app, NSM_FAULT_ENABLE_TIMEOUT);
}

static void enabling_tick(nsm_app *app)
{
    const nsm_app_drive *d1 = &app->drive[0];
    const nsm_app_drive *d2 = &app->drive[1];
    if (supervise_drives(app, 0)) return;
    if ((app->pending & P_ENABLE) == 0u && d1->hb_new && d2->hb_new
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

static void handle_requests(nsm_app *app)
{
    uint32_t n = app->overrun_reports - app->overrun_seen;
    app->overrun_seen += n;
    app->cnt.overruns += n;
    if (app->estop_requests != app->estop_seen) {
        app->estop_seen = app->estop_requests;
        enter_fault(app, NSM_FAULT_ESTOP);
    }
    if (app->health.bus_off) enter_fault(app, NSM_FAULT_CAN_BUS_OFF);
    /* error-passive: the board's frames still go out but the bus is failing; a
     * short burst is tolerated, a persistent one latches a fault */
    app->error_passive_age = app->health.error_passive ? sat_inc(app->error_passive_age) : 0u;
    if (app->error_passive_age > app->cfg.error_passive_ticks) enter_fault(app, NSM_FAULT_CAN_ERROR_PASSIVE);
    if (n != 0u) enter_fault(app, NSM_FAULT_TICK_OVERRUN);
    if (app->clear_requests != app->clear_seen) {
        if (app->state == NSM_APP_FAULT && app->config_ok) {
            /* Leave FAULT only once its zero-torque and IDLE/Estop frames are out. */
            if (app->fault_zero_left == 0u && (app->pending & P_SAFE) == 0u) {
                app->clear_seen = app->clear_requests;
                app->fault = NSM_FAULT_NONE;
                app->fault_axis = 0u;
                app->pending |= P_CLEAR1 | P_CLEAR2;
                app->drive[0].hb_new = 0u;
                app->drive[1].hb_new = 0u;
                set_state(app, NSM_APP_WAIT_DRIVES);
            }
        } else {
            if (app->state == NSM_APP_WAIT_DRIVES) {
                app->pending |= P_CLEAR1 | P_CLEAR2;
                app->drive[0].hb_new = 0u;
                app->drive[1].hb_new = 0u;
            }
            app->clear_seen = app->clear_requests;
        }
    }
}

static void send_periodic(nsm_app *app)
{
    nsm_can_frame f;
    int controlled = app->state == NSM_APP_APPROACH || app->state == NSM_APP_HOLD
                  || app->state == NSM_APP_TRACKING || app->state == NSM_APP_STOPPED;
    if (app->status_phase == 0u) {
        nsm_proto_status st;
        unsigned i;
        st.ctrl_state = (uint8_t)app->state;
        st.fault_code = (uint8_t)app->fault;
        st.ctrl_law = (uint8_t)app->cfg.ctrl.law;
        st.drives_alive = 0u;
        for (i = 0; i < 2u; i++) {
            if (app->drive[i].hb_seen && app->drive[i].hb_age_ticks <= app->cfg.heartbeat_timeout_ticks)
                st.drives_alive = (uint8_t)(st.drives_alive | (1u << i));
        }
        st.torque_saturated = controlled ? (uint8_t)(app->out.flags & (NSM_CTRL_SAT_J1 | NSM_CTRL_SAT_J2)) : 0u;
        st.tick_overruns = app->cnt.overruns;
        st.tick_time_max_ns = app->cnt.tick_time_max_us > UINT32_MAX / 1000u ? UINT32_MAX
                                                                              : app->cnt.tick_time_max_us * 1000u;
        st.can_tx_errors = app->health.tx_errors;
        st.can_rx_errors = app->health.rx_errors;
        if (nsm_proto_encode_status(&st, &f) == NSM_OK) (void)send(app, &f);
    }
    if (app->telemetry_phase == 0u) {
        nsm_proto_telemetry tm;
        unsigned i;
        for (i = 0; i < 2u; i++) {
            tm.sx_m_s[i] = app->out.sx_m_s.v[i];
            tm.err_m[i] = app->out.dx_m.v[i];
        }
        if (nsm_proto_encode_telemetry(&tm, &f) == NSM_OK) (void)send(app, &f);
    }
    app->status_phase = app->status_phase + 1u >= app->cfg.status_period_ticks ? 0u : app->status_phase + 1u;
    app->telemetry_phase =
        app->telemetry_phase + 1u >= app->cfg.telemetry_period_ticks ? 0u : app->telemetry_phase + 1u;
}

void nsm_app_tick(nsm_app *app)
{
    uint64_t t0;
    uint64_t t1;
    uint32_t dt;
    unsigned i;
    uint32_t carried;
    int flushed;
    nsm_app_state entry_state;
    if (app == NULL) return;
    t0 = nsm_hal_time_us();
    for (i = 0; i < 2u; i++) {
        app->drive[i].hb_age_ticks = sat_inc(app->drive[i].hb_age_ticks);
        app->drive[i].enc_age_ticks = sat_inc(app->drive[i].enc_age_ticks);
        app->drive[i].enc_bad = 0u;
        app->drive[i].enc_overspeed = 0u;
        app->drive[i].enc_beyond_limit = 0u;
    }
    app->ticks_since_step = sat_inc(app->ticks_since_step);
    app->state_ticks = sat_inc(app->state_ticks);
    drain(app);
    nsm_hal_can_health(&app->health);
    carried = app->pending;
    entry_state = app->state;
    app->tx_left = app->cfg.tx_frames_per_tick;
    /* Requests and bus faults first: a fault drops queued enable frames before they can go out. */
    handle_requests(app);
    /* Without a controller output to protect (ENABLING, FAULT), queued commands
     * (mode, closed loop, IDLE, Estop) go first; the zero-torque frames take what
     * is left of the tick's budget. */
    if (app->state == NSM_APP_ENABLING) enabling_precheck(app);
    flushed = app->state == NSM_APP_ENABLING || app->state == NSM_APP_FAULT;
    if (flushed) flush_pending(app, carried);

    switch (app->state) {
    case NSM_APP_BOOT:
        set_state(app, NSM_APP_WAIT_DRIVES);
        break;
    case NSM_APP_WAIT_DRIVES:
        /* Not while Clear_Errors is still queued: the heartbeats must postdate it. */
        if ((app->pending & (P_CLEAR1 | P_CLEAR2)) == 0u && drive_ok_for_enable(app, 0u)
            && drive_ok_for_enable(app, 1u)) {
            set_state(app, NSM_APP_ENABLING);
            app->pending |= P_ENABLE;
            send_zero_torque(app);
        }
        break;
    case NSM_APP_ENABLING:
        enabling_tick(app);
        break;
    case NSM_APP_APPROACH:
    case NSM_APP_HOLD:
    case NSM_APP_TRACKING:
    case NSM_APP_STOPPED:
        controlled_tick(app);
        break;
    case NSM_APP_FAULT:
        if (entry_state == NSM_APP_FAULT && app->fault_zero_left > 0u) {
            send_zero_torque(app);
            app->fault_zero_left--;
        }
        break;
    default:
        enter_fault(app, NSM_FAULT_ASSERT);
        break;
    }

    /* otherwise after this tick's torque frames */
    if (!flushed) flush_pending(app, carried);
    send_periodic(app);
    nsm_hal_fault_output(app->state == NSM_APP_FAULT ? 1 : 0);
    app->cnt.ticks++;
    t1 = nsm_hal_time_us();
    dt = t1 - t0 > (uint64_t)UINT32_MAX ? UINT32_MAX : (uint32_t)(t1 - t0);
    app->cnt.tick_time_last_us = dt;
    if (dt > app->cnt.tick_time_max_us) app->cnt.tick_time_max_us = dt;
    nsm_hal_watchdog_refresh();
}

void nsm_app_report_overrun(nsm_app *app)
{
    if (app != NULL) app->overrun_reports++;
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
    return &app->drive[axis - 1u];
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
    static const char *const names[] = {"NONE", "FEEDBACK_TIMEOUT", "FEEDBACK_STALE", "BAD_MEASUREMENT",
                                        "NONFINITE_OUTPUT", "DRIVE_ERROR", "DRIVE_LEFT_CLOSED_LOOP",
                                        "ENABLE_TIMEOUT", "JOINT_LIMIT", "WORKSPACE_LIMIT", "SINGULARITY",
                                        "TICK_OVERRUN", "CAN_BUS_OFF", "CAN_ERROR_PASSIVE", "ESTOP", "ASSERT",
                                        "CONFIG_INVALID", "HEARTBEAT_TIMEOUT", "OVERSPEED", "TRACKING_ERROR"};
    unsigned i = (unsigned)f;
    return i < sizeof names / sizeof names[0] ? names[i] : "?";
}
