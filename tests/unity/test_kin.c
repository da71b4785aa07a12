/* Unity tests of the 2-link kinematics against independent computations. */
#include <math.h>

#include "nsm_err.h"
#include "nsm_kin.h"
#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static const double L1 = 0.5, L2 = 0.35;
static nsm_geom geom(double k)
{
    nsm_geom g = {tu_r(k * L1), tu_r(k * L2)};
    return g;
}

static void jac_at(double k, double q1, double q2, nsm_mat2 *j)
{
    nsm_geom g = geom(k);
    nsm_wvec2 q = {{nsm_acc_from_double(q1), nsm_acc_from_double(q2)}};
    nsm_trig t;
    nsm_kin_trig(&q, &t);
    nsm_kin_jacobian(&g, &t, j);
}

static void test_kin_fk_matches_direct_formula_over_workspace(void)
{
    nsm_geom g = geom(1.0);
    double worst = 0;
    for (int a = -20; a <= 20; a++) {
        for (int b = -20; b <= 20; b++) {
            double q1 = a * 0.157, q2 = b * 0.157;
            nsm_wvec2 q = {{nsm_acc_from_double(q1), nsm_acc_from_double(q2)}}, x;
            nsm_trig t;
            nsm_kin_trig(&q, &t);
            nsm_kin_fk(&g, &t, &x);
            double ex = L1 * cos(q1) + L2 * cos(q1 + q2), ey = L1 * sin(q1) + L2 * sin(q1 + q2);
            worst = fmax(worst, fmax(fabs(nsm_acc_to_double(x.v[0]) - ex), fabs(nsm_acc_to_double(x.v[1]) - ey)));
        }
    }
    /* fixed: wide trig (1e-6), plus the Q15.16 rounding of l2 = 0.35 m (6.1e-6 m) */
    TU_ASSERT_BELOW(worst, TU_TOL(1e-6, 8e-6));
}

static void test_kin_jacobian_matches_finite_differences_of_fk(void)
{
    const double h = 1e-6;
    double worst = 0;
    for (int a = 0; a < 12; a++) {
        for (int b = 1; b < 12; b++) {
            double q[2] = {-3.0 + a * 0.5, -2.9 + b * 0.5};
            nsm_mat2 j;
            jac_at(1.0, q[0], q[1], &j);
            for (int col = 0; col < 2; col++) {
                double qp[2] = {q[0], q[1]}, qm[2] = {q[0], q[1]};
                qp[col] += h;
                qm[col] -= h;
                double dx = (L1 * cos(qp[0]) + L2 * cos(qp[0] + qp[1]) - L1 * cos(qm[0]) - L2 * cos(qm[0] + qm[1])) / (2 * h);
                double dy = (L1 * sin(qp[0]) + L2 * sin(qp[0] + qp[1]) - L1 * sin(qm[0]) - L2 * sin(qm[0] + qm[1])) / (2 * h);
                worst = fmax(worst, fmax(fabs(tu_d(j.m[0][col]) - dx), fabs(tu_d(j.m[1][col]) - dy)));
            }
        }
    }
    TU_ASSERT_BELOW(worst, TU_TOL(1e-5, 1e-4));
}

static void test_kin_inverse_times_jacobian_is_identity(void)
{
    const double ks[3] = {0.1, 1.0, 1.9};
    double worst = 0;
    for (int kk = 0; kk < 3; kk++) {
        nsm_geom g = geom(ks[kk]);
        nsm_real det_min = tu_r(0.05 * ks[kk] * ks[kk] * L1 * L2);
        for (int a = 0; a < 16; a++) {
            for (int b = 0; b < 16; b++) {
                double q2 = 0.2 + b * 0.17; /* stays away from the singularity */
                nsm_wvec2 q = {{nsm_acc_from_double(-3.0 + a * 0.4), nsm_acc_from_double(q2)}};
                nsm_trig t;
                nsm_mat2 j, ji, p;
                nsm_kin_trig(&q, &t);
                nsm_kin_jacobian(&g, &t, &j);
                TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_mat2_inv(&j, det_min, &ji));
                nsm_mat2_mul(&j, &ji, &p);
                for (int r = 0; r < 2; r++) {
                    for (int c = 0; c < 2; c++) worst = fmax(worst, fabs(tu_d(p.m[r][c]) - (r == c ? 1.0 : 0.0)));
                }
            }
        }
    }
    TU_ASSERT_BELOW(worst, TU_TOL(1e-5, 5e-3));
}

static void test_kin_inverse_guard_rejects_singular_and_keeps_output(void)
{
    nsm_mat2 j, ji = {{{tu_r(7), tu_r(7)}, {tu_r(7), tu_r(7)}}};
    jac_at(1.0, 0.3, 0.01, &j); /* |sin q2| = 0.01 < 0.05 */
    TEST_ASSERT_EQUAL_INT(NSM_ERR_SINGULAR, nsm_mat2_inv(&j, tu_r(0.05 * L1 * L2), &ji));
    TEST_ASSERT_EQUAL_DOUBLE(7.0, tu_d(ji.m[0][0]));
    jac_at(1.0, 0.3, 0.0, &j); /* exactly singular */
    TEST_ASSERT_EQUAL_INT(NSM_ERR_SINGULAR, nsm_mat2_inv(&j, tu_r(1e-4), &ji));
    jac_at(1.0, 0.3, 0.2, &j); /* sin q2 = 0.199 passes */
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_mat2_inv(&j, tu_r(0.05 * L1 * L2), &ji));
}

/* The controller's closed-form inverse of the estimated Jacobian (nsm_kin_jacobian_inv, 1/sin q2)
 * against the exact inverse at the same angles and link lengths: J(q) Jinv(q) = I with J in double,
 * over multi-turn angles, both elbow branches (sin q2 > 0 and < 0), angles just above the guard
 * (|sin q2| = 1.01 sin_q2_min) and the 0.1x / 1x / 1.9x estimated arms. */
static const double SIN_Q2_MIN = 0.05;

static void inv_l_of(const nsm_geom *g, nsm_real inv_l[2])
{
    inv_l[0] = nsm_div(NSM_ONE, g->l1_m); /* as nsm_ctrl_init forms them */
    inv_l[1] = nsm_div(NSM_ONE, g->l2_m);
}

static void test_kin_closed_form_inverse_times_jacobian_is_identity(void)
{
    const double ks[3] = {0.1, 1.0, 1.9};
    const double PI = 3.14159265358979323846;
    const double s_near = 1.01 * SIN_Q2_MIN; /* just above the guard */
    const double q2_base[9] = {asin(s_near), 0.06, 0.2, 0.7, 1.2, PI / 2, 2.0, 2.6, PI - asin(s_near)};
    const int turns[3] = {-2, 0, 3};
    double worst_id = 0, worst_rel = 0, worst_id_near = 0, max_entry = 0;
    int n = 0, n_near = 0;
    for (int kk = 0; kk < 3; kk++) {
        nsm_geom g = geom(ks[kk]);
        nsm_real inv_l[2];
        inv_l_of(&g, inv_l);
        const double l1 = tu_d(g.l1_m), l2 = tu_d(g.l2_m); /* the lengths the build holds */
        for (int a = 0; a < 13; a++) {
            const double q1_in = -31.4 + a * 5.2333; /* -5 to +5 turns */
            for (int b = 0; b < 18; b++) {
                for (int tt = 0; tt < 3; tt++) {
                    const double q2_in = (b < 9 ? q2_base[b] : -q2_base[b - 9]) + 2.0 * PI * turns[tt];
                    nsm_wvec2 q = {{nsm_acc_from_double(q1_in), nsm_acc_from_double(q2_in)}};
                    const double q1 = nsm_acc_to_double(q.v[0]), q2 = nsm_acc_to_double(q.v[1]);
                    nsm_trig t;
                    nsm_mat2 ji;
                    nsm_kin_trig(&q, &t);
                    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_kin_jacobian_inv(inv_l, &t, tu_r(SIN_Q2_MIN), &ji));
                    const double s1 = sin(q1), c1 = cos(q1), s12 = sin(q1 + q2), c12 = cos(q1 + q2);
                    const double j[2][2] = {{-(l1 * s1 + l2 * s12), -l2 * s12}, {l1 * c1 + l2 * c12, l2 * c12}};
                    const double det = l1 * l2 * sin(q2);
                    const double je[2][2] = {{l2 * c12 / det, l2 * s12 / det},
                                             {-(l1 * c1 + l2 * c12) / det, -(l1 * s1 + l2 * s12) / det}};
                    double scale = 0, err = 0, id = 0;
                    for (int r = 0; r < 2; r++) {
                        for (int c = 0; c < 2; c++) {
                            scale = fmax(scale, fabs(je[r][c]));
                            err = fmax(err, fabs(tu_d(ji.m[r][c]) - je[r][c]));
                            double p = j[r][0] * tu_d(ji.m[0][c]) + j[r][1] * tu_d(ji.m[1][c]);
                            id = fmax(id, fabs(p - (r == c ? 1.0 : 0.0)));
                        }
                    }
                    worst_id = fmax(worst_id, id);
                    worst_rel = fmax(worst_rel, err / scale);
                    max_entry = fmax(max_entry, scale);
                    if (b == 0 || b == 8 || b == 9 || b == 17) {
                        worst_id_near = fmax(worst_id_near, id);
                        n_near++;
                    }
                    n++;
                }
            }
        }
    }
    printf("  closed-form Jh^-1: %d states (%d at |sin q2| = 1.01 x guard), max |J Jinv - I| = %.3g (near the guard "
           "%.3g), max relative entry error %.3g, largest entry %.3g rad/m\n",
           n, n_near, worst_id, worst_id_near, worst_rel, max_entry);
    TU_ASSERT_ABOVE(max_entry, 900.0); /* the grid reaches the guard at 0.1x: entries ~1e3 rad/m */
    /* measured 3.9e-5 / 3.8e-5 (float), 1.6e-5 / 7.4e-5 (fixed). fixed: sin q2 comes from the Q30
     * polynomial of the wide sine (fit error 5.6e-7, 1.1e-5 relative at |sin q2| = 0.0505), 1/sin q2
     * is exact to 0.5 LSB; float: the multi-turn q1 + q2 is rounded to a float (1.9e-6 rad at 31 rad)
     * before sin(q1 + q2), 3.8e-5 relative to sin q2 at the guard */
    TU_ASSERT_BELOW(worst_rel, TU_TOL(6e-5, 2.5e-5));
    TU_ASSERT_BELOW(worst_id, TU_TOL(6e-5, 1.2e-4));
}

static void test_kin_closed_form_inverse_guard_on_both_elbow_branches(void)
{
    const double PI = 3.14159265358979323846;
    const double ks[2] = {0.1, 1.9};
    const nsm_real sentinel = tu_r(7.0);
    for (int kk = 0; kk < 2; kk++) {
        nsm_geom g = geom(ks[kk]);
        nsm_real inv_l[2];
        inv_l_of(&g, inv_l);
        /* sin q2 = +-0.999 / +-1.001 x guard on both sides of q2 = 0 and of q2 = pi, several turns out */
        const double s_lo = 0.998 * SIN_Q2_MIN, s_hi = 1.002 * SIN_Q2_MIN;
        const double q2s[8] = {asin(s_lo), asin(s_hi), PI - asin(s_lo), PI - asin(s_hi),
                               -asin(s_lo), -asin(s_hi), -PI + asin(s_lo), -PI + asin(s_hi)};
        for (int i = 0; i < 8; i++) {
            for (int turn = -3; turn <= 3; turn += 3) {
                nsm_wvec2 q = {{nsm_acc_from_double(0.4 + turn * 1.7), nsm_acc_from_double(q2s[i] + 2.0 * PI * turn)}};
                nsm_trig t;
                nsm_mat2 ji = {{{sentinel, sentinel}, {sentinel, sentinel}}};
                nsm_kin_trig(&q, &t);
                int rc = nsm_kin_jacobian_inv(inv_l, &t, tu_r(SIN_Q2_MIN), &ji);
                char msg[64];
                (void)snprintf(msg, sizeof msg, "k %.1f q2 %.6f", ks[kk], q2s[i] + 2.0 * PI * turn);
                if (i % 2 == 0) {
                    TEST_ASSERT_EQUAL_INT_MESSAGE(NSM_ERR_SINGULAR, rc, msg);
                    for (int r = 0; r < 2; r++) {
                        for (int c = 0; c < 2; c++) TEST_ASSERT_EQUAL_INT_MESSAGE(1, ji.m[r][c] == sentinel, msg); /* untouched */
                    }
                } else {
                    TEST_ASSERT_EQUAL_INT_MESSAGE(NSM_OK, rc, msg);
                    TU_ASSERT_ABOVE(fabs(tu_d(ji.m[1][1])), 1.0); /* it wrote the inverse */
                }
            }
        }
        /* exactly stretched out and exactly folded: singular whatever the guard */
        const double q2_sing[3] = {0.0, PI, -4.0 * PI};
        for (int i = 0; i < 3; i++) {
            nsm_wvec2 q = {{nsm_acc_from_double(0.3), nsm_acc_from_double(q2_sing[i])}};
            nsm_trig t;
            nsm_mat2 ji;
            nsm_kin_trig(&q, &t);
            TEST_ASSERT_EQUAL_INT(NSM_ERR_SINGULAR, nsm_kin_jacobian_inv(inv_l, &t, tu_r(1e-4), &ji));
        }
        /* the guard is |sin q2| >= sin_q2_min (|det Jh| >= sin_q2_min l1h l2h), not a fixed determinant:
         * a 0.1x arm at sin q2 = 0.3 (|det| = 5e-4 m^2) is regular */
        nsm_wvec2 q = {{nsm_acc_from_double(-0.2), nsm_acc_from_double(asin(0.3))}};
        nsm_trig t;
        nsm_mat2 ji;
        nsm_kin_trig(&q, &t);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_kin_jacobian_inv(inv_l, &t, tu_r(0.25), &ji));
        TEST_ASSERT_EQUAL_INT(NSM_ERR_SINGULAR, nsm_kin_jacobian_inv(inv_l, &t, tu_r(0.31), &ji));
    }
}

static void test_kin_jacobian_dot_matches_finite_differences(void)
{
    const double h = 1e-5;
    double worst = 0;
    nsm_geom g = geom(1.0);
    for (int a = 0; a < 10; a++) {
        double q[2] = {-2.0 + a * 0.45, 0.4 + a * 0.2}, qd[2] = {1.5 - a * 0.3, -0.8 + a * 0.25};
        nsm_wvec2 qv = {{nsm_acc_from_double(q[0]), nsm_acc_from_double(q[1])}};
        nsm_vec2 qdv = {{tu_r(qd[0]), tu_r(qd[1])}};
        nsm_trig t;
        nsm_mat2 jd, jp, jm;
        nsm_kin_trig(&qv, &t);
        nsm_kin_jacobian_dot(&g, &t, &qdv, &jd);
        /* J along q(t) = q + qd t, in double from the closed form */
        double s1p = sin(q[0] + qd[0] * h), s12p = sin(q[0] + q[1] + (qd[0] + qd[1]) * h);
        double c1p = cos(q[0] + qd[0] * h), c12p = cos(q[0] + q[1] + (qd[0] + qd[1]) * h);
        double s1m = sin(q[0] - qd[0] * h), s12m = sin(q[0] + q[1] - (qd[0] + qd[1]) * h);
        double c1m = cos(q[0] - qd[0] * h), c12m = cos(q[0] + q[1] - (qd[0] + qd[1]) * h);
        double e00 = (-(L1 * s1p + L2 * s12p) + (L1 * s1m + L2 * s12m)) / (2 * h);
        double e01 = (-L2 * s12p + L2 * s12m) / (2 * h);
        double e10 = ((L1 * c1p + L2 * c12p) - (L1 * c1m + L2 * c12m)) / (2 * h);
        double e11 = (L2 * c12p - L2 * c12m) / (2 * h);
        (void)jp;
        (void)jm;
        worst = fmax(worst, fmax(fmax(fabs(tu_d(jd.m[0][0]) - e00), fabs(tu_d(jd.m[0][1]) - e01)),
                                 fmax(fabs(tu_d(jd.m[1][0]) - e10), fabs(tu_d(jd.m[1][1]) - e11))));
    }
    TU_ASSERT_BELOW(worst, TU_TOL(1e-4, 5e-4));
}

static void test_kin_jacobian_dot_mul_matches_finite_differences_of_j_times_v(void)
{
    /* d/dt (J(q + qd t) v) at t = 0 for a fixed v, in double from the closed form; and the
     * controller's identity d/dt(J^-1) X = -J^-1 (Jdot (J^-1 X)) against nsm_kin_inv_dot */
    const double h = 1e-5;
    double worst = 0, scale = 0, worst_id = 0;
    nsm_geom g = geom(0.9);
    for (int a = 0; a < 12; a++) {
        double q[2] = {-2.2 + a * 0.4, 0.35 + a * 0.19}, qd[2] = {2.5 - a * 0.45, -1.8 + a * 0.33};
        double v[2] = {1.7 - a * 0.31, -0.9 + a * 0.2};
        nsm_wvec2 qv = {{nsm_acc_from_double(q[0]), nsm_acc_from_double(q[1])}};
        nsm_vec2 qdv = {{tu_r(qd[0]), tu_r(qd[1])}}, vv = {{tu_r(v[0]), tu_r(v[1])}}, y;
        nsm_trig t;
        nsm_kin_trig(&qv, &t);
        nsm_kin_jacobian_dot_mul(&g, &t, &qdv, &vv, &y);
        double jv[2][2];
        for (int sgn = 0; sgn < 2; sgn++) {
            double d = sgn ? -h : h, a1 = q[0] + qd[0] * d, a12 = a1 + q[1] + qd[1] * d;
            double l1 = 0.9 * L1, l2 = 0.9 * L2;
            jv[sgn][0] = -(l1 * sin(a1) + l2 * sin(a12)) * v[0] - l2 * sin(a12) * v[1];
            jv[sgn][1] = (l1 * cos(a1) + l2 * cos(a12)) * v[0] + l2 * cos(a12) * v[1];
        }
        for (int i = 0; i < 2; i++) {
            double fd = (jv[0][i] - jv[1][i]) / (2 * h);
            worst = fmax(worst, fabs(tu_d(y.v[i]) - fd));
            scale = fmax(scale, fabs(fd));
        }
        /* identity: -J^-1 (Jdot (J^-1 x)) == (d/dt J^-1) x */
        nsm_mat2 j, ji, jd, jid;
        nsm_vec2 x = {{tu_r(0.3 - a * 0.05), tu_r(-0.2 + a * 0.04)}}, qr, w, lhs, rhs;
        nsm_kin_jacobian(&g, &t, &j);
        nsm_kin_jacobian_dot(&g, &t, &qdv, &jd);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_mat2_inv(&j, tu_r(0.01 * L1 * L2), &ji));
        nsm_kin_inv_dot(&ji, &jd, &jid);
        nsm_mat2_mul_vec(&jid, &x, &rhs);
        nsm_mat2_mul_vec(&ji, &x, &qr);
        nsm_kin_jacobian_dot_mul(&g, &t, &qdv, &qr, &w);
        nsm_mat2_mul_vec(&ji, &w, &lhs);
        for (int i = 0; i < 2; i++) worst_id = fmax(worst_id, fabs(-tu_d(lhs.v[i]) - tu_d(rhs.v[i])));
    }
    TU_ASSERT_ABOVE(scale, 1.0); /* the check is not vacuous */
    TU_ASSERT_BELOW(worst, TU_TOL(1e-4, 5e-4));
    TU_ASSERT_BELOW(worst_id, TU_TOL(1e-3, 5e-2));
}

static void test_kin_inverse_dot_matches_finite_differences_of_inverse(void)
{
    const double h = 1e-4;
    double worst = 0, scale = 0;
    nsm_geom g = geom(1.0);
    nsm_real det_min = tu_r(0.01 * L1 * L2);
    for (int a = 0; a < 10; a++) {
        double q[2] = {-1.5 + a * 0.3, 0.6 + a * 0.15}, qd[2] = {0.9 - a * 0.2, -0.5 + a * 0.12};
        nsm_wvec2 qv = {{nsm_acc_from_double(q[0]), nsm_acc_from_double(q[1])}};
        nsm_vec2 qdv = {{tu_r(qd[0]), tu_r(qd[1])}};
        nsm_trig t;
        nsm_mat2 j, ji, jd, jid;
        nsm_kin_trig(&qv, &t);
        nsm_kin_jacobian(&g, &t, &j);
        nsm_kin_jacobian_dot(&g, &t, &qdv, &jd);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_mat2_inv(&j, det_min, &ji));
        nsm_kin_inv_dot(&ji, &jd, &jid);
        /* closed-form inverse in double at q -+ qd h */
        double inv[2][2][2];
        for (int sgn = 0; sgn < 2; sgn++) {
            double d = sgn ? -h : h, a1 = q[0] + qd[0] * d, a2 = q[1] + qd[1] * d;
            double det = L1 * L2 * sin(a2);
            inv[sgn][0][0] = L2 * cos(a1 + a2) / det;
            inv[sgn][0][1] = L2 * sin(a1 + a2) / det;
            inv[sgn][1][0] = -(L1 * cos(a1) + L2 * cos(a1 + a2)) / det;
            inv[sgn][1][1] = -(L1 * sin(a1) + L2 * sin(a1 + a2)) / det;
        }
        for (int r = 0; r < 2; r++) {
            for (int c = 0; c < 2; c++) {
                double fd = (inv[0][r][c] - inv[1][r][c]) / (2 * h);
                worst = fmax(worst, fabs(tu_d(jid.m[r][c]) - fd));
                scale = fmax(scale, fabs(fd));
            }
        }
    }
    TU_ASSERT_ABOVE(scale, 1.0); /* the check is not vacuous */
    TU_ASSERT_BELOW(worst, TU_TOL(1e-3, 2e-2) * scale);
}

static void test_kin_estimated_jacobian_scales_with_link_lengths(void)
{
    nsm_mat2 j, jh;
    jac_at(1.0, 0.7, 1.1, &j);
    jac_at(0.1, 0.7, 1.1, &jh);
    for (int r = 0; r < 2; r++) {
        for (int c = 0; c < 2; c++) TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-6, 1e-4), 0.1 * tu_d(j.m[r][c]), tu_d(jh.m[r][c]));
    }
}

static void test_kin_ik_matches_the_closed_form_on_both_branches(void)
{
    /* Newton from 0.3 rad off (the same elbow branch) against q2 = +-acos(c2), q1 = atan2(y, x) - atan2(l2 s2,
     * l1 + l2 c2); a point out of reach is refused and leaves q untouched */
    nsm_geom g = geom(1.0);
    double worst = 0;
    for (int a = 0; a < 8; a++) {
        for (int br = -1; br <= 1; br += 2) {
            double r = 0.3 + a * 0.07, phi = -1.2 + a * 0.3;
            double x[2] = {r * cos(phi), r * sin(phi)};
            double c2 = (r * r - L1 * L1 - L2 * L2) / (2 * L1 * L2);
            double q2 = br * acos(c2), q1 = atan2(x[1], x[0]) - atan2(L2 * sin(q2), L1 + L2 * cos(q2));
            nsm_wvec2 q0 = {{nsm_acc_from_double(q1 + 0.3), nsm_acc_from_double(q2 - br * 0.3)}}, q;
            nsm_vec2 xr = {{tu_r(x[0]), tu_r(x[1])}};
            TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_kin_ik(&g, &q0, &xr, tu_r(0.05), &q));
            worst = fmax(worst, fmax(fabs(nsm_acc_to_double(q.v[0]) - q1), fabs(nsm_acc_to_double(q.v[1]) - q2)));
        }
    }
    /* fixed: the target's Q15.16 rounding (7.6e-6 m) over |J| ~ 0.3 m, and l2's */
    TU_ASSERT_BELOW(worst, TU_TOL(1e-5, 2e-4));
    nsm_wvec2 q0 = {{nsm_acc_from_double(0.2), nsm_acc_from_double(1.0)}}, q = q0;
    nsm_vec2 far = {{tu_r(0.9), tu_r(0.0)}};                                  /* beyond l1 + l2 = 0.85 m */
    TEST_ASSERT_NOT_EQUAL(NSM_OK, nsm_kin_ik(&g, &q0, &far, tu_r(0.05), &q)); /* stretched: singular */
    TEST_ASSERT_TRUE(q.v[0] == q0.v[0] && q.v[1] == q0.v[1]);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_kin_fk_matches_direct_formula_over_workspace);
    RUN_TEST(test_kin_jacobian_matches_finite_differences_of_fk);
    RUN_TEST(test_kin_inverse_times_jacobian_is_identity);
    RUN_TEST(test_kin_inverse_guard_rejects_singular_and_keeps_output);
    RUN_TEST(test_kin_closed_form_inverse_times_jacobian_is_identity);
    RUN_TEST(test_kin_closed_form_inverse_guard_on_both_elbow_branches);
    RUN_TEST(test_kin_jacobian_dot_matches_finite_differences);
    RUN_TEST(test_kin_jacobian_dot_mul_matches_finite_differences_of_j_times_v);
    RUN_TEST(test_kin_inverse_dot_matches_finite_differences_of_inverse);
    RUN_TEST(test_kin_estimated_jacobian_scales_with_link_lengths);
    RUN_TEST(test_kin_ik_matches_the_closed_form_on_both_branches);
    return UNITY_END();
}
