/* The drive link: receive, decode and check the drives' frames (see nsm_link.h). */
#include "nsm_link.h"

#include <stddef.h>
#include <string.h>

#include "nsm_hal.h"

void nsm_link_init(nsm_link *l, const nsm_link_limits *lim)
{
    unsigned i;
    memset(l, 0, sizeof *l);
    l->lim = *lim;
    for (i = 0; i < 2u; i++) {
        l->drive[i].hb_age_ticks = NSM_LINK_AGE_MAX;
        l->drive[i].enc_age_ticks = NSM_LINK_AGE_MAX;
    }
}

/* 1 if two 8-byte payloads are equal: four word loads and two compares (newlib-nano's memcmp is a
 * call and a byte loop; this runs on every encoder frame). */
static int same_payload(const uint8_t *a, const uint8_t *b)
{
    uint32_t a0, a1, b0, b1;
    memcpy(&a0, a, 4u);
    memcpy(&a1, a + 4, 4u);
    memcpy(&b0, b, 4u);
    memcpy(&b1, b + 4, 4u);
    return a0 == b0 && a1 == b1;
}

/* The protocol has no sequence counter. A bit-identical repeat of the
 * previous sample while the joint moves cannot be a new measurement
 * (a replay or a duplicate): it does not count as fresh, so the hold,
 * zero-torque and timeout rules apply to it. "Moves" means more than
 * 50 urad per tick by its own velocity (0.05 rad/s; the circle needs
 * 0.3-0.8): below that a coarse sender (a Q15.16 angle is 15 urad)
 * may legitimately repeat a frame. */
static int is_replay(const nsm_link_limits *lim, const nsm_link_drive *d, const nsm_can_frame *f,
                     const nsm_proto_encoder *e)
{
    return d->enc_seen && nsm_abs(nsm_mul(e->vel_rad_s, lim->tick_s)) > NSM_LINK_REPLAY_MIN_STEP_RAD &&
           same_payload(f->data, d->enc_raw);
}

/* Order: a drive sends one sample per tick, so a newer sample is about
 * one step (or, after lost frames, a few steps) ahead of the one in use
 * along the motion, and an older one (a late duplicate, a delayed frame
 * overtaken by the next) at least a step behind. Behind by more than
 * half a step: older than the one in use, not used (stale). Only while
 * the velocity is about steady: under an acceleration the drive's velocity
 * estimate lags the motion by vel_lag_ticks (2 / (PLL bandwidth x tick)),
 * and a new sample can fall behind the lagging prediction by up to
 * vel_lag_ticks |dv| dt. Steady means 2 vel_lag_ticks |dv| < |v|, so a
 * legitimate sample is never taken for a late one (a margin of 3 on the half
 * step; docs/envelope-analysis.md, R2).
 * Returns how far behind along the motion (rad, > 0) if so, else 0. */
static nsm_real behind_in_steady_motion(const nsm_link_limits *lim, const nsm_link_drive *d, const nsm_proto_encoder *e,
                                        nsm_real dq, nsm_real step)
{
    nsm_real half = nsm_abs(step) / 2;
    nsm_real behind = step > 0 ? nsm_neg(dq) : dq; /* rad, > 0: behind along the motion */
    nsm_real dv = nsm_abs(nsm_sub(e->vel_rad_s, d->enc.vel_rad_s));
    if (nsm_abs(step) > NSM_LINK_REPLAY_MIN_STEP_RAD &&
        nsm_mul(nsm_ldexp(lim->vel_lag_ticks, 1), dv) < nsm_abs(d->enc.vel_rad_s) && behind > half)
        return behind;
    return 0;
}

/* A sample behind the one in use. Further behind than the oldest sample the
 * timeout lets be late, or the second different sample in a row behind the one
 * in use (the stream contradicts that sample: a corrupted one the plausibility
 * check let through): not a late frame, enc_bad. A repeat of the same older
 * frame stays stale. */
static void reject_behind(const nsm_link_limits *lim, nsm_link_drive *d, uint8_t ax, const nsm_can_frame *f,
                          const nsm_proto_encoder *e, nsm_real behind, nsm_real step, nsm_app_counters *cnt)
{
    nsm_real q_late;
    if (behind > nsm_add(nsm_mul(lim->late_steps_max, nsm_abs(step)), lim->max_jump_rad) ||
        (d->ooo_run > 0u && !same_payload(f->data, d->ooo_raw))) {
        d->enc_bad = 1u;
        cnt->rx_implausible++;
        return;
    }
    /* A late sample is not used, but it still shows where the joint was. */
    q_late = nsm_acc_to_real(e->pos_rad);
    if (q_late < lim->q_min_rad[ax - 1u] || q_late > lim->q_max_rad[ax - 1u]) d->enc_beyond_limit = 1u;
    memcpy(d->ooo_raw, f->data, sizeof d->ooo_raw);
    d->ooo_run = 1u;
    d->enc_replays++;
    cnt->rx_out_of_order++;
}

/* Checks of decoded encoder sample e (frame f) of drive d (axis ax, 1 or 2) against the sample in use:
 * 1 if it is new and plausible (to be used), 0 if not (counted; enc_bad / enc_overspeed /
 * enc_beyond_limit set where a fault must follow). Does not store e. */
static int accept_sample(const nsm_link_limits *lim, nsm_link_drive *d, uint8_t ax, const nsm_can_frame *f,
                           const nsm_proto_encoder *e, nsm_app_counters *cnt)
{
    if (is_replay(lim, d, f, e)) {
        d->enc_replays++;
        cnt->rx_replayed++;
        return 0;
    }
    /* Up to the age at which the missing samples latch FEEDBACK_TIMEOUT (an
     * older sample accepted then would hide the timeout). */
    if (d->enc_seen && d->enc_age_ticks <= lim->feedback_timeout_ticks + 1u) {
        nsm_real dq = nsm_acc_to_real(nsm_acc_sub(e->pos_rad, d->enc.pos_rad));
        nsm_real step = nsm_mul(d->enc.vel_rad_s, lim->tick_s); /* expected advance per tick, rad */
        nsm_real behind = behind_in_steady_motion(lim, d, e, dq, step);
        if (behind > 0) {
            reject_behind(lim, d, ax, f, e, behind, step, cnt);
            return 0;
        }
        /* Plausibility, only between samples at most one tick apart (frames
         * carry no timestamp; after a gap the time between them is unknown):
         * the jump against what the previous velocity allows (a flipped bit, a
         * mixed-up drive), and the change of velocity against what the torque
         * limits allow. */
        if (d->enc_age_ticks <= 1u
            && (nsm_abs(nsm_sub(dq, step)) > lim->max_jump_rad
                || nsm_abs(nsm_sub(e->vel_rad_s, d->enc.vel_rad_s)) > lim->max_dqd_rad_s)) {
            d->enc_bad = 1u;
            cnt->rx_implausible++;
            return 0;
        }
    }
    /* Speed limit: a plausible sample of a joint faster than the arm may go
     * (a runaway; or, after a gap, a wrong velocity the checks above could not
     * compare): OVERSPEED. */
    if (nsm_abs(e->vel_rad_s) > lim->qd_max_rad_s) {
        d->enc_overspeed = 1u;
        return 0;
    }
    return 1;
}

/* receive() checked the id (axis ax) and the DLC: the payload only */
static void receive_heartbeat(nsm_link *l, const nsm_can_frame *f, uint8_t ax)
{
    nsm_link_drive *d = &l->drive[ax - 1u];
    nsm_proto_decode_heartbeat_payload(f, &d->hb);
    d->hb_age_ticks = 0u;
    d->hb_seen = 1u;
    d->hb_new = 1u;
}

/* receive() checked the id (axis ax) and the DLC: the payload only */
static void receive_encoder(nsm_link *l, const nsm_can_frame *f, uint8_t ax, nsm_app_counters *cnt)
{
    nsm_proto_encoder e;
    nsm_link_drive *d = &l->drive[ax - 1u];
    if (nsm_proto_decode_encoder_payload(f, &e) != NSM_OK) {
        d->enc_bad = 1u;
        cnt->rx_bad_value++;
        return;
    }
    if (!accept_sample(&l->lim, d, ax, f, &e, cnt)) return;
    d->enc = e;
    memcpy(d->enc_raw, f->data, sizeof d->enc_raw);
    d->enc_age_ticks = 0u;
    d->enc_seen = 1u;
    d->enc_fresh = 1u;
    d->enc_replays = 0u;
    d->ooo_run = 0u;
}

/* One received frame: classify, decode, check, store, count. */
static void receive(nsm_link *l, const nsm_can_frame *f, nsm_app_counters *cnt)
{
    nsm_proto_addr a;
    cnt->rx_frames++;
    if (nsm_proto_classify(f->id, &a) != NSM_OK) {
        cnt->rx_unknown++;
        return;
    }
    if ((int)f->dlc != nsm_proto_expected_dlc(&a)) {
        cnt->rx_malformed++;
        return;
    }
    if (a.axis == NSM_PROTO_AXIS_BOARD) {
        if (a.cmd == NSM_BOARD_CMD_REQUEST) {
            cnt->rx_board_requests++;
            if (l->board_req_n < NSM_LINK_BOARD_REQ_MAX)
                l->board_req[l->board_req_n++] = *f;
            else
                cnt->rx_board_dropped++;
        } else {
            /* Status, Telemetry, Reply, Version: only this board sends them */
            cnt->rx_node_collision++;
            cnt->rx_ignored++;
        }
    } else if (a.cmd == NSM_CMD_HEARTBEAT)
        receive_heartbeat(l, f, a.axis);
    else if (a.cmd == NSM_CMD_GET_ENCODER_ESTIMATES) receive_encoder(l, f, a.axis, cnt);
    else cnt->rx_ignored++;
}

void nsm_link_drain(nsm_link *l, nsm_app_counters *cnt)
{
    unsigned n;
    for (n = 0; n < NSM_LINK_RX_MAX_PER_TICK; n++) {
        nsm_can_frame f;
        if (nsm_hal_can_recv(&f) != 1) break;
        receive(l, &f, cnt);
    }
}
