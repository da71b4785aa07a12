/* User paths: build and check (see nsm_path.h). */
#include "nsm_path.h"

#include <stddef.h>
#include <string.h>

#include "nsm_err.h"

#define PATH_TWO_PI NSM_R(6.283185307179586)
#define PATH_PI NSM_R(3.141592653589793)
/** Points checked along a lap / a move: every 1/PATH_SAMPLES of its duration, both ends included. */
#define PATH_SAMPLES 64u
/** |sin q2| below which the joint speed of a Cartesian velocity counts as unbounded. */
#define PATH_SIN_Q2_MIN NSM_R(0.02)
/** Tolerance of the angle checks (1e-4 of a unit vector: 0.1 mrad). */
#define PATH_EPS NSM_R(1e-4)

static int finite2(const nsm_vec2 *v) { return nsm_is_finite(v->v[0]) && nsm_is_finite(v->v[1]); }

nsm_path_reason nsm_path_build(const nsm_path *p, nsm_traj *tr)
{
    if (p == NULL || tr == NULL) return NSM_PATH_BAD_ARG;
    switch (p->type) {
    case NSM_PATH_DEFAULT: return NSM_PATH_OK;
    case NSM_PATH_CIRCLE:
        if (!finite2(&p->a_m) || !nsm_is_finite(p->radius_m) || !nsm_is_finite(p->phase0_rad)) return NSM_PATH_BAD_ARG;
        if (!(p->radius_m > 0) || p->period_us < 100000u || p->period_us > 32000000u) return NSM_PATH_BAD_ARG;
        if (nsm_abs(p->phase0_rad) > NSM_R(100)) return NSM_PATH_BAD_ARG;
        nsm_traj_circle(tr, &p->a_m, p->radius_m, p->period_us, p->phase0_rad, p->dir);
        return NSM_PATH_OK;
    case NSM_PATH_LINE:
    case NSM_PATH_P2P: {
        int rc;
        if (!finite2(&p->a_m) || !finite2(&p->b_m)) return NSM_PATH_BAD_ARG;
        rc = p->type == NSM_PATH_LINE ? nsm_traj_line(tr, &p->a_m, &p->b_m, p->v_max_m_s, p->a_max_m_s2)
                                      : nsm_traj_p2p(tr, &p->a_m, &p->b_m, p->v_max_m_s, p->a_max_m_s2);
        return rc == NSM_OK ? NSM_PATH_OK : NSM_PATH_BAD_ARG;
    }
    case NSM_PATH_HOLD:
        if (!finite2(&p->a_m) || p->period_us < 1000u || p->period_us > 3600000000u) return NSM_PATH_BAD_ARG;
        nsm_traj_hold_for(tr, &p->a_m, p->period_us);
        return NSM_PATH_OK;
    default: return NSM_PATH_BAD_ARG;
    }
}

static nsm_real norm2(nsm_real x, nsm_real y) { return nsm_sqrt(nsm_add(nsm_mul(x, x), nsm_mul(y, y))); }

/* Every point of the segment within r_min..r_max (exact). */
static int in_workspace(const nsm_traj *tr, const nsm_path_limits *lim)
{
    const nsm_vec2 *a = &tr->p0_m, *b = &tr->p1_m;
    nsm_real lo, hi;
    if (tr->kind == NSM_TRAJ_CIRCLE) {
        nsm_real dc = norm2(a->v[0], a->v[1]);
        lo = nsm_abs(nsm_sub(dc, tr->radius_m)); /* nearest point: ||c| - r| (a circle around the shoulder) */
        hi = nsm_add(dc, tr->radius_m);
    } else if (tr->kind == NSM_TRAJ_HOLD) {
        lo = hi = norm2(a->v[0], a->v[1]);
    } else {
        /* a segment: farthest at an end (convex), nearest at the projection of the origin */
        nsm_real dx = nsm_sub(b->v[0], a->v[0]), dy = nsm_sub(b->v[1], a->v[1]);
        nsm_real dd = nsm_add(nsm_mul(dx, dx), nsm_mul(dy, dy));
        nsm_real t = dd > 0 ? nsm_clamp(nsm_div(nsm_neg(nsm_add(nsm_mul(a->v[0], dx), nsm_mul(a->v[1], dy))), dd), 0,
                                        NSM_ONE)
                            : 0;
        lo = norm2(nsm_add(a->v[0], nsm_mul(t, dx)), nsm_add(a->v[1], nsm_mul(t, dy)));
        hi = nsm_max(norm2(a->v[0], a->v[1]), norm2(b->v[0], b->v[1]));
    }
    return lo >= lim->r_min_m && hi <= lim->r_max_m;
}

/* A joint's limits [lo, hi] (rad, lo < hi) as unit vectors, computed once per check (not per point). */
typedef nsm_path_arc path_arc;

static void arc_of(nsm_real lo, nsm_real hi, path_arc *a)
{
    a->len = nsm_sub(hi, lo);
    a->cl = nsm_cos(lo);
    a->sl = nsm_sin(lo);
    a->ch = nsm_cos(hi);
    a->sh = nsm_sin(hi);
}

/* The angle of the unit vector (c, s) inside the arc, by cross products (no atan2). */
static int angle_in(const path_arc *a, nsm_real c, nsm_real s)
{
    nsm_real lo_x = nsm_sub(nsm_mul(a->cl, s), nsm_mul(a->sl, c)); /* cross(lo, theta) */
    nsm_real x_hi = nsm_sub(nsm_mul(c, a->sh), nsm_mul(s, a->ch)); /* cross(theta, hi) */
    if (a->len >= PATH_TWO_PI) return 1;
    if (a->len <= PATH_PI) return lo_x >= nsm_neg(PATH_EPS) && x_hi >= nsm_neg(PATH_EPS);
    /* a long arc: outside only strictly inside the short complement from hi to lo */
    return !(nsm_neg(x_hi) > PATH_EPS && nsm_neg(lo_x) > PATH_EPS);
}

/* The joint angles' sines and cosines at a point. */
typedef struct {
    nsm_real c1, s1, c2, s2, c12, s12;
} path_pose;

/* The nominal inverse kinematics of one sample on one elbow branch (sign of sin q2): 0 if out of reach, else 1. */
static int pose_of(const nsm_path_limits *lim, const nsm_traj_sample *smp, int branch, path_pose *p)
{
    nsm_real l1 = lim->geom.l1_m, l2 = lim->geom.l2_m;
    nsm_real x = nsm_acc_to_real(smp->x_m.v[0]), y = nsm_acc_to_real(smp->x_m.v[1]);
    nsm_real r2 = nsm_add(nsm_mul(x, x), nsm_mul(y, y));
    nsm_real k1, k2;
    if (!(r2 > 0)) return 0;
    p->c2 = nsm_div(nsm_sub(r2, nsm_add(nsm_mul(l1, l1), nsm_mul(l2, l2))), nsm_mul(NSM_R(2), nsm_mul(l1, l2)));
    if (p->c2 > NSM_ONE || p->c2 < nsm_neg(NSM_ONE)) return 0; /* out of reach */
    p->s2 = nsm_sqrt(nsm_sub(NSM_ONE, nsm_mul(p->c2, p->c2)));
    if (branch) p->s2 = nsm_neg(p->s2);
    k1 = nsm_add(l1, nsm_mul(l2, p->c2));
    k2 = nsm_mul(l2, p->s2);
    p->c1 = nsm_div(nsm_add(nsm_mul(x, k1), nsm_mul(y, k2)), r2);
    p->s1 = nsm_div(nsm_sub(nsm_mul(y, k1), nsm_mul(x, k2)), r2);
    p->s12 = nsm_add(nsm_mul(p->s1, p->c2), nsm_mul(p->c1, p->s2));
    p->c12 = nsm_sub(nsm_mul(p->c1, p->c2), nsm_mul(p->s1, p->s2));
    return 1;
}

/* |tau|, the joint torque of the nominal inverse dynamics at one sample (see nsm_path_torque_peak): 0 near the
 * singularity (unbounded). */
static int torque_at(const nsm_path_limits *lim, const path_pose *p, const nsm_traj_sample *smp, const nsm_real g_Nm[2],
                     nsm_vec2 *tau)
{
    nsm_real l1 = lim->geom.l1_m, l2 = lim->geom.l2_m;
    nsm_real ha = lim->inertia_kgm2[0], hb = lim->inertia_kgm2[1], hd = lim->inertia_kgm2[2];
    nsm_real det, i11, i12, i21, i22, qd1, qd2, q12, w1, w2, ax, ay, h11, h12, h22, hb_s2, b1, b2;
    nsm_real m11, m12, m21, m22, u1, u2, t1, t2;
    if (nsm_abs(p->s2) < PATH_SIN_Q2_MIN) return 0;
    det = nsm_mul(nsm_mul(l1, l2), p->s2);
    /* J^-1 = [l2 c12, l2 s12; -(l1 c1 + l2 c12), -(l1 s1 + l2 s12)] / det */
    i11 = nsm_div(nsm_mul(l2, p->c12), det);
    i12 = nsm_div(nsm_mul(l2, p->s12), det);
    i21 = nsm_neg(nsm_div(nsm_add(nsm_mul(l1, p->c1), nsm_mul(l2, p->c12)), det));
    i22 = nsm_neg(nsm_div(nsm_add(nsm_mul(l1, p->s1), nsm_mul(l2, p->s12)), det));
    qd1 = nsm_add(nsm_mul(i11, smp->xd_m_s.v[0]), nsm_mul(i12, smp->xd_m_s.v[1]));
    qd2 = nsm_add(nsm_mul(i21, smp->xd_m_s.v[0]), nsm_mul(i22, smp->xd_m_s.v[1]));
    q12 = nsm_add(qd1, qd2);
    w1 = nsm_mul(qd1, qd1);
    w2 = nsm_mul(q12, q12);
    ax = nsm_add(nsm_mul(nsm_mul(l1, p->c1), w1), nsm_mul(nsm_mul(l2, p->c12), w2));
    ay = nsm_add(nsm_mul(nsm_mul(l1, p->s1), w1), nsm_mul(nsm_mul(l2, p->s12), w2));
    u1 = nsm_add(nsm_mul(i11, ax), nsm_mul(i12, ay));
    u2 = nsm_add(nsm_mul(i21, ax), nsm_mul(i22, ay));
    h11 = nsm_add(ha, nsm_mul(NSM_R(2), nsm_mul(hb, p->c2)));
    h12 = nsm_add(hd, nsm_mul(hb, p->c2));
    h22 = hd;
    /* M = H J^-1 */
    m11 = nsm_add(nsm_mul(h11, i11), nsm_mul(h12, i21));
    m12 = nsm_add(nsm_mul(h11, i12), nsm_mul(h12, i22));
    m21 = nsm_add(nsm_mul(h12, i11), nsm_mul(h22, i21));
    m22 = nsm_add(nsm_mul(h12, i12), nsm_mul(h22, i22));
    /* tau = H J^-1 Xddot_d + H u + C(q, qdot) qdot, u = -J^-1 Jdot qdot = J^-1 (l1 (c1, s1) qd1^2 + l2 (c12, s12)
     * (qd1 + qd2)^2), C(q, qdot) qdot = b s2 (-(2 qd1 qd2 + qd2^2), qd1^2) */
    hb_s2 = nsm_mul(hb, p->s2);
    b1 = nsm_add(nsm_neg(nsm_mul(hb_s2, nsm_add(nsm_mul(NSM_R(2), nsm_mul(qd1, qd2)), nsm_mul(qd2, qd2)))),
                 nsm_add(nsm_mul(h11, u1), nsm_mul(h12, u2)));
    b2 = nsm_add(nsm_mul(hb_s2, w1), nsm_add(nsm_mul(h12, u1), nsm_mul(h22, u2)));
    t1 = nsm_add(nsm_add(nsm_mul(m11, smp->xdd_m_s2.v[0]), nsm_mul(m12, smp->xdd_m_s2.v[1])), b1);
    t2 = nsm_add(nsm_add(nsm_mul(m21, smp->xdd_m_s2.v[0]), nsm_mul(m22, smp->xdd_m_s2.v[1])), b2);
    if (g_Nm != NULL) { /* Y_g g: (g1 cos q1 + g2 cos(q1 + q2), g2 cos(q1 + q2)) */
        nsm_real gg2 = nsm_mul(g_Nm[1], p->c12);
        t1 = nsm_add(t1, nsm_add(nsm_mul(g_Nm[0], p->c1), gg2));
        t2 = nsm_add(t2, gg2);
    }
    tau->v[0] = nsm_abs(t1);
    tau->v[1] = nsm_abs(t2);
    return 1;
}

/* |J K_d^-1 H J^-1 u| at one pose, s (m/s of Cartesian velocity disturbance per m/s^2 of acceleration along u): the
 * un-learned inertia torque of an acceleration along u through K_d, back in Cartesian space; 0 if singular. */
static nsm_real inertia_gain(const nsm_path_limits *lim, const path_pose *p, const nsm_vec2 *u)
{
    nsm_real l1 = lim->geom.l1_m, l2 = lim->geom.l2_m;
    nsm_real ha = lim->inertia_kgm2[0], hb = lim->inertia_kgm2[1], hd = lim->inertia_kgm2[2];
    nsm_real det, qa1, qa2, h11, h12, t1, t2, s1, s2;
    if (nsm_abs(p->s2) < PATH_SIN_Q2_MIN || !(lim->kd_Nms_rad[0] > 0) || !(lim->kd_Nms_rad[1] > 0)) return 0;
    det = nsm_mul(nsm_mul(l1, l2), p->s2);
    /* qdd = J^-1 u */
    qa1 = nsm_div(nsm_add(nsm_mul(nsm_mul(l2, p->c12), u->v[0]), nsm_mul(nsm_mul(l2, p->s12), u->v[1])), det);
    qa2 = nsm_neg(nsm_div(nsm_add(nsm_mul(nsm_add(nsm_mul(l1, p->c1), nsm_mul(l2, p->c12)), u->v[0]),
                                  nsm_mul(nsm_add(nsm_mul(l1, p->s1), nsm_mul(l2, p->s12)), u->v[1])),
                          det));
    h11 = nsm_add(ha, nsm_mul(NSM_R(2), nsm_mul(hb, p->c2)));
    h12 = nsm_add(hd, nsm_mul(hb, p->c2));
    /* S_q = K_d^-1 H qdd */
    t1 = nsm_div(nsm_add(nsm_mul(h11, qa1), nsm_mul(h12, qa2)), lim->kd_Nms_rad[0]);
    t2 = nsm_div(nsm_add(nsm_mul(h12, qa1), nsm_mul(hd, qa2)), lim->kd_Nms_rad[1]);
    /* J S_q, J = [-l1 s1 - l2 s12, -l2 s12; l1 c1 + l2 c12, l2 c12] */
    s1 = nsm_sub(nsm_neg(nsm_mul(nsm_add(nsm_mul(l1, p->s1), nsm_mul(l2, p->s12)), t1)),
                 nsm_mul(nsm_mul(l2, p->s12), t2));
    s2 = nsm_add(nsm_mul(nsm_add(nsm_mul(l1, p->c1), nsm_mul(l2, p->c12)), t1), nsm_mul(nsm_mul(l2, p->c12), t2));
    return norm2(s1, s2);
}

/* The peak error of a straight move's un-learned inertia torque, m (see nsm_path.h): gain_s = max |J K_d^-1 H J^-1 u|
 * over its points. */
static nsm_real inertia_error(const nsm_traj *tr, const nsm_path_limits *lim, nsm_real gain_s)
{
    nsm_real sab = lim->sqrt_ab_1_s, g_step;
    if (!(sab > 0)) return 0;
    g_step = nsm_div(NSM_R(0.36787944117144233), sab); /* 1 / (e sqrt(alpha beta)), s */
    if (tr->kind == NSM_TRAJ_LINE) {
        /* the acceleration steps by a at the ends, by 2 a at a triangle's apex (no cruise) */
        nsm_real jump = tr->duration_us > 2u * tr->ramp_us ? tr->accel_m_s2 : nsm_ldexp(tr->accel_m_s2, 1);
        return nsm_mul(g_step, nsm_mul(nsm_mul(lim->k_max, jump), gain_s));
    }
    {
        /* the quintic: peak |acceleration| 5.7735 D / T^2, peak |jerk| 60 D / T^3 (at its ends) */
        nsm_real dist = norm2(nsm_sub(tr->p1_m.v[0], tr->p0_m.v[0]), nsm_sub(tr->p1_m.v[1], tr->p0_m.v[1]));
        nsm_real t_s = nsm_div(nsm_from_int((int32_t)(tr->duration_us / 1000u)), NSM_R(1000));
        nsm_real a_pk = nsm_div(nsm_mul(NSM_R(5.773502691896258), dist), nsm_mul(t_s, t_s));
        nsm_real j_pk = nsm_div(nsm_mul(NSM_R(10.392304845413264), a_pk), t_s); /* 60 / 5.7735 = 10.39 */
        nsm_real d = nsm_mul(nsm_mul(lim->k_max, gain_s), a_pk);
        return nsm_min(nsm_mul(g_step, d), nsm_div(nsm_div(nsm_mul(nsm_mul(lim->k_max, gain_s), j_pk), sab), sab));
    }
}

/* One point on one elbow branch: 0 outside the joint limits, else 1, and *fast = 1 if a joint speed exceeds half
 * the speed limit or the torque bound half a torque limit. */
static int point_ok(const nsm_path_limits *lim, const path_arc arc[2], const nsm_traj_sample *smp, int branch,
                    const nsm_vec2 *u, int *fast, nsm_real *gain_s)
{
    nsm_real l1 = lim->geom.l1_m, l2 = lim->geom.l2_m;
    path_pose p;
    nsm_real det, lim2, qd1, qd2;
    nsm_vec2 tau;
    if (!pose_of(lim, smp, branch, &p)) return 0;
    if (!angle_in(&arc[1], p.c2, p.s2)) return 0;
    if (!angle_in(&arc[0], p.c1, p.s1)) return 0;
    if (nsm_abs(p.s2) < PATH_SIN_Q2_MIN) {
        *fast = 1;
        return 1;
    }
    if (u != NULL) *gain_s = nsm_max(*gain_s, inertia_gain(lim, &p, u));
    /* qd = J^-1 Xdot_d, J = [-l1 s1 - l2 s12, -l2 s12; l1 c1 + l2 c12, l2 c12], det = l1 l2 s2 */
    det = nsm_mul(nsm_mul(l1, l2), p.s2);
    qd1 = nsm_div(nsm_add(nsm_mul(nsm_mul(l2, p.c12), smp->xd_m_s.v[0]), nsm_mul(nsm_mul(l2, p.s12), smp->xd_m_s.v[1])),
                  det);
    qd2 = nsm_neg(nsm_div(nsm_add(nsm_mul(nsm_add(nsm_mul(l1, p.c1), nsm_mul(l2, p.c12)), smp->xd_m_s.v[0]),
                                  nsm_mul(nsm_add(nsm_mul(l1, p.s1), nsm_mul(l2, p.s12)), smp->xd_m_s.v[1])),
                          det));
    lim2 = lim->qd_max_rad_s / 2;
    if (nsm_abs(qd1) > lim2 || nsm_abs(qd2) > lim2) *fast = 1;
    if (!torque_at(lim, &p, smp, NULL, &tau) || tau.v[0] > lim->tau_max_Nm[0] / 2 || tau.v[1] > lim->tau_max_Nm[1] / 2)
        *fast = 1;
    return 1;
}

/* The time of check point k (0 .. path_points(tr) - 1), us: every 1/PATH_SAMPLES of the duration (one point for a
 * hold), then for a LINE the ends of its two ramps (its largest speed at full acceleration). */
static unsigned path_points(const nsm_traj *tr)
{
    if (tr->kind == NSM_TRAJ_HOLD || tr->duration_us == 0u) return 1u;
    return PATH_SAMPLES + 1u + (tr->kind == NSM_TRAJ_LINE ? 2u : 0u);
}

static uint64_t point_time_us(const nsm_traj *tr, unsigned k)
{
    uint64_t span = tr->duration_us;
    if (path_points(tr) == 1u) return 0u;
    if (k <= PATH_SAMPLES) return span * k / PATH_SAMPLES;
    if (tr->ramp_us == 0u || tr->ramp_us >= span) return span;
    return k == PATH_SAMPLES + 1u ? (uint64_t)tr->ramp_us - 1u : span - tr->ramp_us + 1u;
}

unsigned nsm_path_points(const nsm_traj *tr) { return tr == NULL ? 0u : path_points(tr); }

int nsm_path_torque_point(const nsm_traj *tr, const nsm_path_limits *lim, int branch, const nsm_real g_Nm[2],
                          unsigned k, nsm_vec2 *tau_Nm)
{
    nsm_traj_sample smp;
    path_pose p;
    if (tr == NULL || lim == NULL || tau_Nm == NULL || k >= path_points(tr)) return 0;
    nsm_traj_eval(tr, point_time_us(tr, k), &smp);
    return pose_of(lim, &smp, branch != 0, &p) && torque_at(lim, &p, &smp, g_Nm, tau_Nm);
}

int nsm_path_torque_peak(const nsm_traj *tr, const nsm_path_limits *lim, int branch, const nsm_real g_Nm[2],
                         nsm_vec2 *peak_Nm)
{
    unsigned k, n;
    if (tr == NULL || lim == NULL || peak_Nm == NULL) return 0;
    peak_Nm->v[0] = peak_Nm->v[1] = 0;
    n = path_points(tr);
    for (k = 0; k < n; k++) {
        nsm_vec2 tau;
        if (!nsm_path_torque_point(tr, lim, branch, g_Nm, k, &tau)) return 0;
        peak_Nm->v[0] = nsm_max(peak_Nm->v[0], tau.v[0]);
        peak_Nm->v[1] = nsm_max(peak_Nm->v[1], tau.v[1]);
    }
    return 1;
}

void nsm_path_scan_begin(nsm_path_scan *s, const nsm_traj *tr, const nsm_path_limits *lim)
{
    nsm_real len;
    memset(s, 0, sizeof *s);
    s->ok[0] = s->ok[1] = 1;
    s->done = 1;
    s->reason = NSM_PATH_BAD_ARG;
    if (tr == NULL || lim == NULL) return;
    s->reason = NSM_PATH_WORKSPACE;
    if (!in_workspace(tr, lim)) return;
    s->reason = NSM_PATH_OK;
    s->done = 0;
    s->straight = tr->kind == NSM_TRAJ_LINE || tr->kind == NSM_TRAJ_MOVE;
    /* a straight move's direction u (the sign does not change |J K_d^-1 H J^-1 u|) */
    s->u.v[0] = nsm_sub(tr->p1_m.v[0], tr->p0_m.v[0]);
    s->u.v[1] = nsm_sub(tr->p1_m.v[1], tr->p0_m.v[1]);
    len = norm2(s->u.v[0], s->u.v[1]);
    if (s->straight && len > 0) {
        s->u.v[0] = nsm_div(s->u.v[0], len);
        s->u.v[1] = nsm_div(s->u.v[1], len);
    } else {
        s->straight = 0;
    }
    arc_of(lim->q_min_rad[0], lim->q_max_rad[0], &s->arc[0]);
    arc_of(lim->q_min_rad[1], lim->q_max_rad[1], &s->arc[1]);
    s->n = path_points(tr);
}

/* After the last point: TOO_FAST, then ENVELOPE. */
static nsm_path_reason scan_finish(const nsm_path_scan *s, const nsm_traj *tr, const nsm_path_limits *lim)
{
    nsm_vec2 acc;
    nsm_real a_norm;
    if (!((s->ok[0] && !s->fast[0]) || (s->ok[1] && !s->fast[1]))) return NSM_PATH_TOO_FAST;
    if (!lim->envelope) return NSM_PATH_OK;
    nsm_traj_peak_accel(tr, &acc);
    a_norm = norm2(acc.v[0], acc.v[1]);
    if (s->straight) {
        /* the un-learned inertia torque's error on a branch that passed (the larger if both did: the check does
         * not know which one the arm is on) */
        int b = (s->ok[0] && !s->fast[0]) ? 0 : 1;
        nsm_real g = (s->ok[0] && !s->fast[0] && s->ok[1] && !s->fast[1]) ? nsm_max(s->gain_s[0], s->gain_s[1])
                                                                          : s->gain_s[b];
        if (inertia_error(tr, lim, g) >= NSM_R(NSM_PATH_E_MAX_M)) return NSM_PATH_ENVELOPE;
    }
    for (unsigned i = 0; i < 2u; i++) {
        nsm_real need = nsm_mul(lim->k_dev, acc.v[i]), avail = lim->ki_m_s2[i];
        /* a straight move: both axes peak together along u = acc / |acc| (a circle's axes peak a quarter lap
         * apart, and the per-axis bound is already the norm's: tanh(x u) / u >= tanh(x) for u <= 1) */
        if (s->straight && a_norm > 0 && lim->e_max_gain[i] > 0)
            avail = nsm_mul(lim->ki_full_m_s2[i], nsm_tanh(nsm_mul(lim->e_max_gain[i], nsm_div(acc.v[i], a_norm))));
        if (need > 0 && need >= avail) return NSM_PATH_ENVELOPE;
    }
    return NSM_PATH_OK;
}

int nsm_path_scan_step(nsm_path_scan *s, const nsm_traj *tr, const nsm_path_limits *lim, unsigned points)
{
    unsigned done_now = 0u;
    if (s->done) return 1;
    while (s->k < s->n && done_now < points) {
        nsm_traj_sample smp;
        int b;
        nsm_traj_eval(tr, point_time_us(tr, s->k), &smp);
        for (b = 0; b < 2; b++) {
            if (s->ok[b] && !point_ok(lim, s->arc, &smp, b, s->straight ? &s->u : NULL, &s->fast[b], &s->gain_s[b]))
                s->ok[b] = 0;
        }
        s->k++;
        done_now++;
        if (!s->ok[0] && !s->ok[1]) {
            s->reason = NSM_PATH_JOINT_LIMIT;
            s->done = 1;
            return 1;
        }
    }
    if (s->k < s->n) return 0;
    s->reason = scan_finish(s, tr, lim);
    s->done = 1;
    return 1;
}

nsm_path_reason nsm_path_check(const nsm_traj *tr, const nsm_path_limits *lim)
{
    nsm_path_scan s;
    nsm_path_scan_begin(&s, tr, lim);
    (void)nsm_path_scan_step(&s, tr, lim, s.n);
    return s.reason;
}

const char *nsm_path_reason_name(nsm_path_reason r)
{
    switch (r) {
    case NSM_PATH_OK: return "OK";
    case NSM_PATH_BAD_ARG: return "BAD_ARG";
    case NSM_PATH_WORKSPACE: return "WORKSPACE";
    case NSM_PATH_JOINT_LIMIT: return "JOINT_LIMIT";
    case NSM_PATH_TOO_FAST: return "TOO_FAST";
    case NSM_PATH_ENVELOPE: return "ENVELOPE";
    default: return "?";
    }
}
