/* Kinematics of the 2-link planar arm (see nsm_kin.h). */
#include "nsm_kin.h"
#include "nsm_err.h"

void nsm_kin_trig(const nsm_wvec2 *q_rad, nsm_trig *t)
{
    nsm_acc q12 = nsm_acc_add(q_rad->v[0], q_rad->v[1]);
    nsm_sincos_unit(q_rad->v[0], &t->s1u, &t->c1u);
    nsm_sincos_unit(q12, &t->s12u, &t->c12u);
    t->s1w = nsm_acc_from_unit(t->s1u);
    t->c1w = nsm_acc_from_unit(t->c1u);
    t->s12w = nsm_acc_from_unit(t->s12u);
    t->c12w = nsm_acc_from_unit(t->c12u);
#if defined(NSM_FIXED) && NSM_FIXED
    /* sin q2 from its own phase (the Q30 polynomial, 5.6e-7 absolute: 1.1e-5 relative at the guard), not
     * from the Q31.32 products of the identity below; its cosine is not needed */
    t->s2w = nsm_sin_acc(q_rad->v[1]);
#else
    /* sin q2 = sin(q12 - q1) = s12 c1 - c12 s1: two products, not a third sincos */
    t->s2w = t->s12w * t->c1w - t->c12w * t->s1w;
#endif
    t->s1 = nsm_real_from_unit(t->s1u);
    t->c1 = nsm_real_from_unit(t->c1u);
    t->s12 = nsm_real_from_unit(t->s12u);
    t->c12 = nsm_real_from_unit(t->c12u);
}

void nsm_kin_fk(const nsm_geom *g, const nsm_trig *t, nsm_wvec2 *x_m)
{
    /* nsm_acc_scale of the accumulator values, from the units: one SMULL each in the fixed build */
    x_m->v[0] = nsm_acc_add(nsm_acc_scale_unit(t->c1u, g->l1_m), nsm_acc_scale_unit(t->c12u, g->l2_m));
    x_m->v[1] = nsm_acc_add(nsm_acc_scale_unit(t->s1u, g->l1_m), nsm_acc_scale_unit(t->s12u, g->l2_m));
}

void nsm_kin_jacobian(const nsm_geom *g, const nsm_trig *t, nsm_mat2 *j)
{
    nsm_real a = nsm_mul(g->l1_m, t->s1), b = nsm_mul(g->l2_m, t->s12);
    nsm_real c = nsm_mul(g->l1_m, t->c1), d = nsm_mul(g->l2_m, t->c12);
    j->m[0][0] = nsm_neg(nsm_add(a, b));
    j->m[0][1] = nsm_neg(b);
    j->m[1][0] = nsm_add(c, d);
    j->m[1][1] = d;
}

void nsm_kin_jacobian_dot(const nsm_geom *g, const nsm_trig *t, const nsm_vec2 *qd_rad_s, nsm_mat2 *jd)
{
    nsm_real w1 = qd_rad_s->v[0];
    nsm_real w12 = nsm_add(qd_rad_s->v[0], qd_rad_s->v[1]);
    /* d/dt of each entry of J: sin -> cos * angle rate, cos -> -sin * angle rate */
    nsm_real l1c1w = nsm_mul(nsm_mul(g->l1_m, t->c1), w1);
    nsm_real l2c12w = nsm_mul(nsm_mul(g->l2_m, t->c12), w12);
    nsm_real l1s1w = nsm_mul(nsm_mul(g->l1_m, t->s1), w1);
    nsm_real l2s12w = nsm_mul(nsm_mul(g->l2_m, t->s12), w12);
    jd->m[0][0] = nsm_neg(nsm_add(l1c1w, l2c12w));
    jd->m[0][1] = nsm_neg(l2c12w);
    jd->m[1][0] = nsm_neg(nsm_add(l1s1w, l2s12w));
    jd->m[1][1] = nsm_neg(l2s12w);
}

void nsm_kin_jacobian_dot_mul(const nsm_geom *g, const nsm_trig *t, const nsm_vec2 *qd_rad_s, const nsm_vec2 *v,
                              nsm_vec2 *y)
{
    /* Jdot v = -[l1 c1 w1 v1 + l2 c12 w12 (v1 + v2), l1 s1 w1 v1 + l2 s12 w12 (v1 + v2)] */
    nsm_real w12 = nsm_add(qd_rad_s->v[0], qd_rad_s->v[1]);
    nsm_real a = nsm_mul(nsm_mul(g->l1_m, qd_rad_s->v[0]), v->v[0]);
    nsm_real b = nsm_mul(nsm_mul(g->l2_m, w12), nsm_add(v->v[0], v->v[1]));
    nsm_vec2 r;
    r.v[0] = nsm_neg(nsm_add(nsm_mul(t->c1, a), nsm_mul(t->c12, b)));
    r.v[1] = nsm_neg(nsm_add(nsm_mul(t->s1, a), nsm_mul(t->s12, b)));
    *y = r;
}

nsm_real nsm_mat2_det(const nsm_mat2 *a)
{
    return nsm_sub(nsm_mul(a->m[0][0], a->m[1][1]), nsm_mul(a->m[0][1], a->m[1][0]));
}

int nsm_mat2_inv(const nsm_mat2 *a, nsm_real det_min, nsm_mat2 *inv)
{
    nsm_real r; /* 1 / det */
#if defined(NSM_FIXED) && NSM_FIXED
    /* The estimated Jacobian of a 0.1x arm has det ~ 1e-3 m^2: a Q15.16
     * determinant would keep only ~7 significant bits. Form it exactly in
     * Q31.32 and take the reciprocal from there (one 64-bit division). */
    int64_t det_q32 = (int64_t)a->m[0][0] * a->m[1][1] - (int64_t)a->m[0][1] * a->m[1][0];
    int64_t mag_q32 = det_q32 < 0 ? -det_q32 : det_q32;
    if (mag_q32 == 0 || mag_q32 < (int64_t)det_min * 65536) {
        return NSM_ERR_SINGULAR;
    }
    /* 2^48 / det_q32 is 1/det in Q15.16; |det| >= 2^-16 keeps it in range */
    int64_t rq = ((INT64_C(1) << 48) + mag_q32 / 2) / mag_q32;
    r = nsm_sat64(det_q32 < 0 ? -rq : rq);
#else
    nsm_real det = nsm_mat2_det(a);
    if (!(nsm_abs(det) >= det_min) || det == 0) {
        return NSM_ERR_SINGULAR;
    }
    r = nsm_div(NSM_ONE, det);
#endif
    /* one reciprocal, four products: cheaper than four divisions on Cortex-M */
    inv->m[0][0] = nsm_mul(a->m[1][1], r);
    inv->m[0][1] = nsm_neg(nsm_mul(a->m[0][1], r));
    inv->m[1][0] = nsm_neg(nsm_mul(a->m[1][0], r));
    inv->m[1][1] = nsm_mul(a->m[0][0], r);
    return NSM_OK;
}

int nsm_kin_jacobian_inv(const nsm_real inv_l[2], const nsm_trig *t, nsm_real sin_q2_min, nsm_mat2 *jinv)
{
    nsm_real s2 = nsm_acc_to_real(t->s2w);
    if (!(nsm_abs(s2) >= sin_q2_min) || s2 == 0) {
        return NSM_ERR_SINGULAR;
    }
    nsm_real r; /* 1 / sin q2 */
#if defined(NSM_FIXED) && NSM_FIXED
    /* 2^48 / (sin q2 in Q31.32) is 1/sin q2 in Q15.16, to 0.5 LSB */
    int64_t mag = t->s2w < 0 ? -t->s2w : t->s2w;
    /* |sin q2| < 1: 32-bit digits (no libgcc division); |sin q2| >= 1 (+ rounding) keeps the 64-bit one */
    int64_t rq = mag < (INT64_C(1) << 32) ? (int64_t)nsm_udiv64_32((UINT64_C(1) << 48) + (uint64_t)mag / 2u, (uint32_t)mag)
                                          : ((INT64_C(1) << 48) + mag / 2) / mag;
    r = nsm_sat64(t->s2w < 0 ? -rq : rq);
#else
    r = NSM_ONE / s2;
#endif
    /* the entries in the accumulator format: the estimated lengths of a 0.1x
     * arm make 1/l ~ 20 1/m, and Q15.16 entries would lose 4 bits */
    nsm_acc e00 = nsm_acc_scale_unit(t->c12u, inv_l[0]);
    nsm_acc e01 = nsm_acc_scale_unit(t->s12u, inv_l[0]);
    nsm_acc e10 = nsm_acc_add(nsm_acc_scale_unit(t->c1u, inv_l[1]), e00);
    nsm_acc e11 = nsm_acc_add(nsm_acc_scale_unit(t->s1u, inv_l[1]), e01);
    jinv->m[0][0] = nsm_acc_to_real(nsm_acc_scale(e00, r));
    jinv->m[0][1] = nsm_acc_to_real(nsm_acc_scale(e01, r));
    jinv->m[1][0] = nsm_neg(nsm_acc_to_real(nsm_acc_scale(e10, r)));
    jinv->m[1][1] = nsm_neg(nsm_acc_to_real(nsm_acc_scale(e11, r)));
    return NSM_OK;
}

int nsm_kin_ik(const nsm_geom *g, const nsm_wvec2 *q0_rad, const nsm_vec2 *x_m, nsm_real sin_q2_min, nsm_wvec2 *q_rad)
{
    nsm_real inv_l[2];
    nsm_wvec2 q = *q0_rad, xw;
    nsm_trig t;
    nsm_mat2 ji;
    nsm_vec2 e, dq;
    unsigned k, i;
    inv_l[0] = nsm_div(NSM_ONE, g->l1_m);
    inv_l[1] = nsm_div(NSM_ONE, g->l2_m);
    for (k = 0; k <= NSM_KIN_IK_ITERS; k++) {
        nsm_kin_trig(&q, &t);
        nsm_kin_fk(g, &t, &xw);
        for (i = 0; i < 2u; i++) e.v[i] = nsm_acc_to_real(nsm_acc_sub(nsm_acc_from_real(x_m->v[i]), xw.v[i]));
        if (k == NSM_KIN_IK_ITERS) break; /* the last pass only measures the residual */
        if (nsm_kin_jacobian_inv(inv_l, &t, sin_q2_min, &ji) != NSM_OK) return NSM_ERR_SINGULAR;
        nsm_mat2_mul_vec(&ji, &e, &dq);
        for (i = 0; i < 2u; i++)
            q.v[i] = nsm_acc_add(
                q.v[i], nsm_acc_from_real(nsm_clamp(dq.v[i], nsm_neg(NSM_KIN_IK_STEP_RAD), NSM_KIN_IK_STEP_RAD)));
    }
    if (!(nsm_abs(e.v[0]) <= NSM_KIN_IK_TOL_M) || !(nsm_abs(e.v[1]) <= NSM_KIN_IK_TOL_M)) return NSM_ERR_VALUE;
    *q_rad = q;
    return NSM_OK;
}

void nsm_mat2_mul_vec(const nsm_mat2 *a, const nsm_vec2 *x, nsm_vec2 *y)
{
    nsm_vec2 r;
    r.v[0] = nsm_add(nsm_mul(a->m[0][0], x->v[0]), nsm_mul(a->m[0][1], x->v[1]));
    r.v[1] = nsm_add(nsm_mul(a->m[1][0], x->v[0]), nsm_mul(a->m[1][1], x->v[1]));
    *y = r;
}

void nsm_mat2_mul(const nsm_mat2 *a, const nsm_mat2 *b, nsm_mat2 *c)
{
    nsm_mat2 r;
    for (int i = 0; i < 2; i++) {
        for (int k = 0; k < 2; k++) {
            r.m[i][k] = nsm_add(nsm_mul(a->m[i][0], b->m[0][k]), nsm_mul(a->m[i][1], b->m[1][k]));
        }
    }
    *c = r;
}

void nsm_kin_inv_dot(const nsm_mat2 *jinv, const nsm_mat2 *jdot, nsm_mat2 *jinv_dot)
{
    nsm_mat2 t;
    nsm_mat2_mul(jdot, jinv, &t);
    nsm_mat2_mul(jinv, &t, jinv_dot);
    for (int i = 0; i < 2; i++) {
        for (int k = 0; k < 2; k++) {
            jinv_dot->m[i][k] = nsm_neg(jinv_dot->m[i][k]);
        }
    }
}
