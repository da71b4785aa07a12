/* Desired trajectories (see nsm_traj.h). */
#include "nsm_traj.h"

#define NSM_TWO_PI NSM_R(6.283185307179586)

void nsm_traj_paper_circle(nsm_traj *tr)
{
    tr->kind = NSM_TRAJ_CIRCLE;
    tr->p0_m.v[0] = NSM_R(0.5);
    tr->p0_m.v[1] = NSM_R(0.0);
    tr->p1_m = tr->p0_m;
    tr->radius_m = NSM_R(0.1);
    tr->phase0_rad = NSM_R(0.0);
    tr->duration_us = 2500000u;
}

/* 1 / (us * 1e-6) in 1/s; durations from 1 ms to 32 s (fixed-point range) */
static nsm_real inv_seconds(uint32_t us)
{
    uint32_t ms = us / 1000u;
    if (ms < 1u) ms = 1u;
    if (ms > 32000u) ms = 32000u;
    return nsm_div(NSM_R(1000), nsm_from_int((int32_t)ms));
}

void nsm_traj_move(nsm_traj *tr, const nsm_vec2 *p0_m, const nsm_vec2 *p1_m, uint32_t duration_us)
{
    tr->kind = NSM_TRAJ_MOVE;
    tr->p0_m = *p0_m;
    tr->p1_m = *p1_m;
    tr->v0t_m.v[0] = tr->v0t_m.v[1] = 0;
    tr->radius_m = 0;
    tr->phase0_rad = 0;
    tr->duration_us = duration_us > 0u ? duration_us : 1u;
}

void nsm_traj_move_from(nsm_traj *tr, const nsm_vec2 *p0_m, const nsm_vec2 *v0_m_s, const nsm_vec2 *p1_m,
                        uint32_t duration_us)
{
    nsm_real t_s;
    nsm_traj_move(tr, p0_m, p1_m, duration_us);
    /* the duration in s as the quintic's 1 / inv_seconds() sees it (whole ms, 1 ms .. 32 s) */
    t_s = nsm_div(NSM_ONE, inv_seconds(tr->duration_us));
    for (int i = 0; i < 2; i++) {
        nsm_real v = v0_m_s->v[i];
        if (!nsm_is_finite(v)) v = 0;
        if (v > NSM_R(NSM_TRAJ_V0_MAX_M_S)) v = NSM_R(NSM_TRAJ_V0_MAX_M_S);
        if (v < NSM_R(-NSM_TRAJ_V0_MAX_M_S)) v = NSM_R(-NSM_TRAJ_V0_MAX_M_S);
        tr->v0t_m.v[i] = nsm_mul(v, t_s);
    }
}

void nsm_traj_hold(nsm_traj *tr, const nsm_vec2 *p_m)
{
    tr->kind = NSM_TRAJ_HOLD;
    tr->p0_m = *p_m;
    tr->p1_m = *p_m;
    tr->radius_m = 0;
    tr->phase0_rad = 0;
    tr->duration_us = 0;
}

/* u in [0, 1] as nsm_real from an integer ratio, without overflow */
static nsm_real ratio(uint64_t num, uint32_t den)
{
    if (num >= den) return NSM_ONE;
#if defined(NSM_FIXED) && NSM_FIXED
    return (nsm_real)nsm_udiv64_32(num << 16, den); /* num < den: the quotient is < 2^16 */
#else
    return (nsm_real)(uint32_t)num / (nsm_real)den; /* num < den: fits; exact below 2^24 us (16.7 s) */
#endif
}


/* num / den in [0, 1) in the accumulator format (the circle's phase resolution) */
static nsm_acc ratio_wide(uint64_t num, uint32_t den)
{
#if defined(NSM_FIXED) && NSM_FIXED
    return (nsm_acc)nsm_udiv64_32(num << 32, den); /* num < den < 2^32: the quotient fits 32 bits */
#else
    return (nsm_acc)(uint32_t)num / (nsm_acc)den; /* num < den <= 2^32 - 1 */
#endif
}

static void eval_hold(const nsm_vec2 *p, nsm_traj_sample *out)
{
    out->x_m.v[0] = nsm_acc_from_real(p->v[0]);
    out->x_m.v[1] = nsm_acc_from_real(p->v[1]);
    out->xd_m_s.v[0] = out->xd_m_s.v[1] = 0;
    out->xdd_m_s2.v[0] = out->xdd_m_s2.v[1] = 0;
}

static void eval_move(const nsm_traj *tr, uint64_t t_us, nsm_traj_sample *out)
{
    if (t_us >= tr->duration_us) {
        eval_hold(&tr->p1_m, out);
        return;
    }
    /* quintic s(u) = 10u^3 - 15u^4 + 6u^5 with s, s', s'' zero-matched at both ends, plus the start
     * velocity's term v0 T g(u), g = u - 6u^3 + 8u^4 - 3u^5: g(0) = g(1) = 0, g'(0) = 1, g'(1) = 0,
     * g''(0) = g''(1) = 0 (skipped for a move from rest) */
    nsm_real u = ratio(t_us, tr->duration_us);
    nsm_real u2 = nsm_mul(u, u), u3 = nsm_mul(u2, u);
    nsm_real s = nsm_mul(u3, nsm_add(NSM_R(10), nsm_mul(u, nsm_add(NSM_R(-15), nsm_mul(NSM_R(6), u)))));
    nsm_real ds = nsm_mul(u2, nsm_add(NSM_R(30), nsm_mul(u, nsm_add(NSM_R(-60), nsm_mul(NSM_R(30), u)))));
    nsm_real dds = nsm_mul(u, nsm_add(NSM_R(60), nsm_mul(u, nsm_add(NSM_R(-180), nsm_mul(NSM_R(120), u)))));
    /* g, g', g'' from s: g = u - u^3 + u^4 / 2 - s / 2 (two products instead of nine) */
    nsm_real g = 0, dg = 0, ddg = 0;
    int moving = tr->v0t_m.v[0] != 0 || tr->v0t_m.v[1] != 0;
    if (moving) {
        nsm_real u4 = nsm_mul(u3, u);
        g = nsm_sub(nsm_add(nsm_sub(u, u3), u4 / 2), s / 2);
        dg = nsm_sub(nsm_add(nsm_sub(NSM_ONE, nsm_add(u2, nsm_add(u2, u2))), nsm_add(u3, u3)), ds / 2);
        ddg = nsm_sub(nsm_mul(NSM_R(6), nsm_sub(u2, u)), dds / 2);
    }
    /* d/dt = (1/T) d/du */
    nsm_real inv_t = inv_seconds(tr->duration_us); /* 1/s */
    nsm_real inv_t2 = nsm_mul(inv_t, inv_t);
    for (int i = 0; i < 2; i++) {
        nsm_real d = nsm_sub(tr->p1_m.v[i], tr->p0_m.v[i]);
        nsm_real vt = tr->v0t_m.v[i];
        nsm_acc x = nsm_acc_add(nsm_acc_from_real(tr->p0_m.v[i]), nsm_mul_wide(d, s));
        nsm_real dx = nsm_mul(d, ds), ddx = nsm_mul(d, dds);
        if (moving) {
            x = nsm_acc_add(x, nsm_mul_wide(vt, g));
            dx = nsm_add(dx, nsm_mul(vt, dg));
            ddx = nsm_add(ddx, nsm_mul(vt, ddg));
        }
        out->x_m.v[i] = x;
        out->xd_m_s.v[i] = nsm_mul(dx, inv_t);
        out->xdd_m_s2.v[i] = nsm_mul(ddx, inv_t2);
    }
}

static void eval_circle(const nsm_traj *tr, uint64_t t_us, nsm_traj_sample *out)
{
    uint32_t period = tr->duration_us > 0u ? tr->duration_us : 1u;
    /* phase from the time within the current lap: exact for any run length */
    /* phase in the wide format: its resolution sets the desired position's */
    /* a 32-bit remainder (hardware UDIV) for the first 71 minutes of a segment */
    uint32_t in_lap = t_us <= UINT32_MAX ? (uint32_t)t_us % period : (uint32_t)(t_us % period);
    nsm_acc frac = ratio_wide(in_lap, period);
    nsm_acc ph = nsm_acc_add(nsm_acc_from_real(tr->phase0_rad), nsm_acc_scale(frac, NSM_TWO_PI));
    nsm_real w = nsm_mul(NSM_TWO_PI, inv_seconds(period)); /* rad/s */
    nsm_acc sw, cw;
    nsm_sincos_acc(ph, &sw, &cw);
    nsm_real s = nsm_acc_to_real(sw), c = nsm_acc_to_real(cw);
    nsm_real rw = nsm_mul(tr->radius_m, w), rw2 = nsm_mul(rw, w);
    out->x_m.v[0] = nsm_acc_add(nsm_acc_from_real(tr->p0_m.v[0]), nsm_acc_scale(cw, tr->radius_m));
    out->x_m.v[1] = nsm_acc_add(nsm_acc_from_real(tr->p0_m.v[1]), nsm_acc_scale(sw, tr->radius_m));
    out->xd_m_s.v[0] = nsm_neg(nsm_mul(rw, s));
    out->xd_m_s.v[1] = nsm_mul(rw, c);
    out->xdd_m_s2.v[0] = nsm_neg(nsm_mul(rw2, c));
    out->xdd_m_s2.v[1] = nsm_neg(nsm_mul(rw2, s));
}

void nsm_traj_eval(const nsm_traj *tr, uint64_t t_us, nsm_traj_sample *out)
{
    switch (tr->kind) {
    case NSM_TRAJ_MOVE: eval_move(tr, t_us, out); break;
    case NSM_TRAJ_CIRCLE: eval_circle(tr, t_us, out); break;
    case NSM_TRAJ_HOLD:
    default: eval_hold(&tr->p0_m, out); break;
    }
}

void nsm_traj_start(const nsm_traj *tr, nsm_vec2 *p_m)
{
    nsm_traj_sample s;
    nsm_traj_eval(tr, 0u, &s);
    p_m->v[0] = nsm_acc_to_real(s.x_m.v[0]);
    p_m->v[1] = nsm_acc_to_real(s.x_m.v[1]);
}
