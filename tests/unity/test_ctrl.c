/* Unity tests of the controllers: presets, the Theorem 2 step against an
 * independent double-precision implementation, Remark 7, the adaptation
 * signs, saturation, the singularity guard, and Theorem 1's regressor
 * against the arm model's inverse dynamics. */
#include <math.h>
#include <string.h>

#include "arm_model.h"
#include "closed_loop.h"
#include "nsm_ctrl.h"
#include "nsm_err.h"
#include "ref_ctrl.h"
#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static nsm_ctrl c;

static void meas(nsm_meas *m, double q1, double q2, double qd1, double qd2)
{
    m->q_rad.v[0] = nsm_acc_from_double(q1);
    m->q_rad.v[1] = nsm_acc_from_double(q2);
    m->qd_rad_s.v[0] = tu_r(qd1);
    m->qd_rad_s.v[1] = tu_r(qd2);
}

static void ref(nsm_traj_sample *r, const double x[2], const double v[2], const double a[2])
{
    for (int i = 0; i < 2; i++) {
        r->x_m.v[i] = nsm_acc_from_double(x[i]);
        r->xd_m_s.v[i] = tu_r(v[i]);
        r->xdd_m_s2.v[i] = tu_r(a[i]);
    }
}

static void test_ctrl_presets_hold_table_2_values(void)
{
    nsm_ctrl_config a, b;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_preset(NSM_PRESET_PAPER_A, &a));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_preset(NSM_PRESET_PAPER_B, &b));
    const double ta[8] = {11, 2.2, 6.5, 2, 0.01, 0.01, 10, 75}, tb[8] = {15, 1.5, 5, 5, 0.01, 0.01, 20, 100};
    const nsm_ctrl_config *cs[2] = {&a, &b};
    const double *ts[2] = {ta, tb};
    for (int k = 0; k < 2; k++) {
        const nsm_ctrl_config *p = cs[k];
        double got[8] = {tu_d(p->kd[0]), tu_d(p->kd[1]), tu_d(p->alpha[0]), tu_d(p->alpha[1]),
                         tu_d(p->ki[0]), tu_d(p->ki[1]), tu_d(p->kappa), tu_d(p->gamma)};
        for (int i = 0; i < 8; i++) TEST_ASSERT_DOUBLE_WITHIN(1e-4, ts[k][i], got[i]);
        TEST_ASSERT_EQUAL_INT(NSM_LAW_NSMC, p->law);
        TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.5, tu_d(p->geom_est.l1_m));
        TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.35, tu_d(p->geom_est.l2_m));
    }
    TEST_ASSERT_EQUAL_STRING("paper-b", nsm_ctrl_preset_name(NSM_PRESET_PAPER_B));
    TEST_ASSERT_NULL(nsm_ctrl_preset_name(NSM_PRESET_COUNT));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_ctrl_preset(NSM_PRESET_COUNT, &a));
}

static void test_ctrl_config_check_rejects_bad_values(void)
{
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_config_check(&cfg));
    nsm_ctrl_config bad = cfg;
    bad.kd[1] = tu_r(-1.0);
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_init(&c, &bad));
    bad = cfg;
    bad.geom_est.l2_m = 0;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&bad));
    bad = cfg;
    bad.tau_max_Nm[0] = 0;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&bad));
    bad = cfg;
    bad.law = (nsm_law)9;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&bad));
#if !TU_FIXED
    bad = cfg;
    bad.lambda = NAN;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&bad));
#endif
}

/* One controller state of the state grid: measurement, reference and integrator states (SI units). */
typedef struct {
    double q[2], qd[2];          /* rad, rad/s */
    double xd[2], vd[2], ad[2];  /* desired X (m), Xdot (m/s), Xddot (m/s^2) */
    double sd[2], sigma[2];      /* S_d (m/s), sigma (s) */
    double w[2][4];              /* ADALINE weights */
} grid_state;

/* The kinds of state of the grid (each on both elbow branches, sign of q2 drawn at random). */
enum {
    GRID_TRACKING = 0, /* on the circle task's neighbourhood, errors 0.2 mm and 2 mm/s */
    GRID_REACHING,     /* converging from up to 5 cm off: errors up to 5 cm and 0.3 m/s, S_d between 0 and S_x */
    GRID_NEAR_GUARD,   /* |sin q2| in [1.01, 3] x sin_q2_min (stretched or folded), errors 2 mm and 20 mm/s */
    GRID_KINDS
};
static const char *const grid_kind_name[GRID_KINDS] = {"tracking", "reaching", "near the guard"};

/* A grid state of the given kind, for Jacobian scale k and the gains ki (m/s^2), alpha (1/s): the
 * Cartesian velocity v of the arm (m/s), the errors dX = X - X_d and dXdot, sigma near the value
 * that holds S_e = 0 while tracking under k (K_i sigma = (1 - k) Xd_dot), S_d and the weights. */
static void grid_gen(uint64_t *rng, int kind, double k, double ki, double alpha, grid_state *g)
{
    const double l1 = 0.5, l2 = 0.35, PI = 3.14159265358979323846;
    const double elbow = tu_uniform(rng, -1, 1) < 0 ? -1.0 : 1.0;
    double xe[2];
    if (kind == GRID_NEAR_GUARD) {
        double s2 = tu_uniform(rng, 1.01, 3.0) * 0.05;
        double q2 = tu_uniform(rng, 0, 1) < 0.5 ? asin(s2) : PI - asin(s2); /* stretched or folded */
        g->q[1] = elbow * q2;
        g->q[0] = tu_uniform(rng, -PI, PI);
        xe[0] = l1 * cos(g->q[0]) + l2 * cos(g->q[0] + g->q[1]);
        xe[1] = l1 * sin(g->q[0]) + l2 * sin(g->q[0] + g->q[1]);
    } else {
        xe[0] = tu_uniform(rng, 0.35, 0.75);
        xe[1] = tu_uniform(rng, -0.25, 0.25);
        double r2 = xe[0] * xe[0] + xe[1] * xe[1];
        g->q[1] = elbow * acos((r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2));
        g->q[0] = atan2(xe[1], xe[0]) - atan2(l2 * sin(g->q[1]), l1 + l2 * cos(g->q[1]));
    }
    const double vmax = kind == GRID_NEAR_GUARD ? 0.05 : 0.3;
    double v[2] = {tu_uniform(rng, -vmax, vmax), tu_uniform(rng, -vmax, vmax)};
    double s1 = sin(g->q[0]), c1 = cos(g->q[0]), s12 = sin(g->q[0] + g->q[1]), c12 = cos(g->q[0] + g->q[1]);
    double det = l1 * l2 * sin(g->q[1]);
    g->qd[0] = (l2 * c12 * v[0] + l2 * s12 * v[1]) / det;
    g->qd[1] = (-(l1 * c1 + l2 * c12) * v[0] - (l1 * s1 + l2 * s12) * v[1]) / det;
    const double ex[GRID_KINDS] = {2e-4, 0.05, 2e-3}, ev[GRID_KINDS] = {2e-3, 0.3, 0.02};
    const double wmax = kind == GRID_TRACKING ? 0.1 : 1.0;
    for (int i = 0; i < 2; i++) {
        double dx = tu_uniform(rng, -ex[kind], ex[kind]), dxd = tu_uniform(rng, -ev[kind], ev[kind]);
        g->xd[i] = xe[i] - dx;
        g->vd[i] = v[i] - dxd;
        g->ad[i] = tu_uniform(rng, -0.7, 0.7);
        g->sigma[i] = ((1.0 - k) * g->vd[i] + tu_uniform(rng, -0.005, 0.005)) / ki;
        /* reaching: S_d decays from S_x(t0) while the sliding mode holds S_e near 0 */
        g->sd[i] = kind == GRID_REACHING ? tu_uniform(rng, 0, 1) * (dxd + alpha * dx) : tu_uniform(rng, -0.005, 0.005);
        for (int j = 0; j < 4; j++) g->w[i][j] = tu_uniform(rng, -wmax, wmax);
    }
}

/* Load a grid state into the firmware controller (already initialised) and the reference. */
static void grid_load(const grid_state *g, nsm_ctrl *fw, ref_state *rs, nsm_meas *m, nsm_traj_sample *r)
{
    fw->started = 1;
    rs->started = 1;
    for (int i = 0; i < 2; i++) {
        rs->sd[i] = g->sd[i];
        rs->sigma[i] = g->sigma[i];
        fw->sd[i] = nsm_acc_from_double(g->sd[i]);
        fw->sigma[i] = nsm_acc_from_double(g->sigma[i]);
        for (int j = 0; j < 4; j++) {
            rs->w[i][j] = g->w[i][j];
            fw->w[i][j] = nsm_acc_from_double(g->w[i][j]);
        }
    }
    meas(m, g->q[0], g->q[1], g->qd[0], g->qd[1]);
    ref(r, g->xd, g->vd, g->ad);
}

/* 10,200 states, 3 Jacobian uncertainties x 3 kinds x both elbow branches: the firmware step (float or
 * fixed) against the double-precision reference, on the torque each drive would get (both clamped to
 * its limit, 50 / 20 N*m: a 1-Lipschitz map, so a difference is never hidden, only cut at the limit);
 * torques beyond the limit are also compared unclamped, relative to their size. No state is skipped.
 * The bound is 0.5% of the torque limit, the fixed-vs-float target of the design, with one measured
 * exception: the fixed build near the guard at 0.1x, where |Jh^-1| reaches 1e3 rad/m and multiplies
 * the Q15.16 rounding of the velocities (Xd_dot, Xdot = J qdot, Jh_dot qr_dot: ~1e-5 m/s, times alpha
 * for the nominal acceleration) into qr_dot and qdd_cont: measured 1.84%, bound 2.5% (docs/design.md).
 * The reference is given the link lengths this build holds (cl_ref_cfg): the fixed build's Q15.16
 * 0.35 m (6.1e-6 m off) is a geometric bias, not an arithmetic error; the direct float vs fixed
 * comparison on the same inputs, and that bias: tests/python/test_ctrl_fixed_vs_float.py. */
static void test_ctrl_nsmc_step_matches_double_reference_on_state_grid(void)
{
    const double ks[3] = {0.1, 1.0, 1.9};
    const int per_kind[GRID_KINDS] = {1400, 1200, 800};
    const double lim[2] = {50.0, 20.0}; /* the drives' torque limits */
    uint64_t rng = 0x9E3779B97F4A7C15u;
    double worst[3][GRID_KINDS] = {{0}}, worst_beyond[3][GRID_KINDS] = {{0}}, worst_nm[3][GRID_KINDS] = {{0}};
    int n = 0, n_beyond = 0, n_elbow_neg = 0;
    for (int kk = 0; kk < 3; kk++) {
        nsm_ctrl_config cfg;
        nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
        cfg.geom_est.l1_m = tu_r(0.5 * ks[kk]);
        cfg.geom_est.l2_m = tu_r(0.35 * ks[kk]);
        cfg.tau_max_Nm[0] = cfg.tau_max_Nm[1] = tu_r(30000.0); /* compare unsaturated torques */
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
        ref_cfg rc = cl_ref_cfg(&cfg);
        for (int kind = 0; kind < GRID_KINDS; kind++) {
            for (int it = 0; it < per_kind[kind]; it++) {
                grid_state g;
                grid_gen(&rng, kind, ks[kk], tu_d(cfg.ki[0]), tu_d(cfg.alpha[0]), &g);
                ref_state rs;
                nsm_meas m;
                nsm_traj_sample r;
                nsm_ctrl_out o;
                ref_out ro;
                grid_load(&g, &c, &rs, &m, &r);
                TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_step(&c, &m, &r, 1000u, &o));
                ref_ctrl_step(&rc, &rs, g.q, g.qd, g.xd, g.vd, g.ad, 1e-3, &ro);
                for (int i = 0; i < 2; i++) {
                    double tf = tu_d(o.tau_Nm.v[i]), tr = ro.tau[i];
                    double e = fabs(fmax(-lim[i], fmin(lim[i], tf)) - fmax(-lim[i], fmin(lim[i], tr)));
                    worst[kk][kind] = fmax(worst[kk][kind], e / lim[i]);
                    worst_nm[kk][kind] = fmax(worst_nm[kk][kind], e);
                    if (fabs(tr) > lim[i]) {
                        n_beyond++;
                        worst_beyond[kk][kind] = fmax(worst_beyond[kk][kind], fabs(tf - tr) / fabs(tr));
                    }
                    /* the states advanced the same way */
                    char msg[160];
                    snprintf(msg, sizeof msg, "k %.1f %s q %.3f %.3f qd %.3f %.3f flags %u/%d tau %.3f/%.3f se %.5f/%.5f",
                             ks[kk], grid_kind_name[kind], g.q[0], g.q[1], g.qd[0], g.qd[1], o.flags, ro.saturated, tf,
                             tr, tu_d(o.se_m_s.v[i]), ro.se[i]);
                    TEST_ASSERT_EQUAL_INT_MESSAGE(0, (int)o.flags, msg);
                    TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(TU_TOL(1e-5, 1e-4), rs.sigma[i], nsm_acc_to_double(c.sigma[i]), msg);
                }
                if (g.q[1] < 0) n_elbow_neg++;
                n++;
            }
        }
    }
    TEST_ASSERT_TRUE(n >= 10000);
    printf("  nsmc step vs double reference: %d states (%d x 3 k: tracking, reaching, near the guard; %d with q2 < 0), "
           "%d joint torques beyond the limit. max |dtau| in %% of the torque limit, N*m (beyond the limit: %% of |tau|):\n",
           n, per_kind[0] + per_kind[1] + per_kind[2], n_elbow_neg, n_beyond);
    for (int kk = 0; kk < 3; kk++) {
        printf("    Jh x%.1f:", ks[kk]);
        for (int kind = 0; kind < GRID_KINDS; kind++) {
            printf(" %s %.3g%% %.3g N*m (%.3g%%)%s", grid_kind_name[kind], 100.0 * worst[kk][kind], worst_nm[kk][kind],
                   100.0 * worst_beyond[kk][kind], kind + 1 < GRID_KINDS ? "," : "\n");
        }
    }
    TU_ASSERT_ABOVE(n_elbow_neg, n / 3); /* both elbow branches */
    for (int kk = 0; kk < 3; kk++) {
        for (int kind = 0; kind < GRID_KINDS; kind++) {
            double bound = (TU_FIXED && kind == GRID_NEAR_GUARD && ks[kk] < 0.5) ? 0.025 : 0.005;
            TU_ASSERT_BELOW(worst[kk][kind], bound);
            TU_ASSERT_BELOW(worst_beyond[kk][kind], bound);
        }
    }
}

static void test_ctrl_first_step_has_no_reaching_phase(void)
{
    /* S_d(t0) = S_x(t0): S_e(t0) = 0, and with the exact Jacobian qr_dot = qdot, S_q = 0 */
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    meas(&m, 0.2, 1.3, 0.4, -0.3);
    double x[2] = {0.55, 0.1}, v[2] = {0.2, -0.1}, a[2] = {0.3, 0.1};
    ref(&r, x, v, a);
    nsm_ctrl_step(&c, &m, &r, 1000u, &o);
    TU_ASSERT_ABOVE(fabs(tu_d(o.sx_m_s.v[0])), 0.1);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.0, tu_d(o.se_m_s.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.0, tu_d(o.se_m_s.v[1]));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-5, 2e-4), 0.0, tu_d(o.sq_rad_s.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-5, 2e-4), 0.0, tu_d(o.sq_rad_s.v[1]));
}

static void test_ctrl_remark7_ki_zero_sd_zero_gives_plain_nominal_reference(void)
{
    /* With K_i = 0, S_d = 0 and W = 0, Theorem 2 is the PD law through Jh^-1 */
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_PAPER_B, &cfg);
    cfg.ki[0] = cfg.ki[1] = 0;
    cfg.geom_est.l1_m = tu_r(0.1 * 0.5);
    cfg.geom_est.l2_m = tu_r(0.1 * 0.35);
    uint64_t rng = 42;
    double worst = 0;
    for (int it = 0; it < 200; it++) {
        nsm_meas m;
        nsm_traj_sample r;
        nsm_ctrl_out o, op;
        meas(&m, tu_uniform(&rng, -1, 1), tu_uniform(&rng, 0.6, 2.2), tu_uniform(&rng, -1, 1), tu_uniform(&rng, -1, 1));
        double x[2] = {tu_uniform(&rng, 0.4, 0.6), tu_uniform(&rng, -0.1, 0.1)};
        double v[2] = {tu_uniform(&rng, -0.2, 0.2), tu_uniform(&rng, -0.2, 0.2)}, a[2] = {0.1, -0.2};
        ref(&r, x, v, a);
        cfg.law = NSM_LAW_NSMC;
        nsm_ctrl_init(&c, &cfg);
        c.started = 1; /* S_d = 0: past t0 */
        nsm_ctrl_step(&c, &m, &r, 1000u, &o);
        cfg.law = NSM_LAW_PD;
        nsm_ctrl_init(&c, &cfg);
        nsm_ctrl_step(&c, &m, &r, 1000u, &op);
        for (int i = 0; i < 2; i++) {
            worst = fmax(worst, fabs(tu_d(o.tau_Nm.v[i]) - tu_d(op.tau_Nm.v[i])));
            TEST_ASSERT_DOUBLE_WITHIN(1e-3, tu_d(op.qr_dot_rad_s.v[i]), tu_d(o.qr_dot_rad_s.v[i]));
        }
    }
    TU_ASSERT_BELOW(worst, TU_TOL(1e-4, 1e-2));
}

static void test_ctrl_weight_update_descends_the_lyapunov_function(void)
{
    /* eq. 26: w_i' = -Gamma x_i S_q_i, so after one step the ADALINE output
     * for the same inputs moves against S_q (the stable sign for V in eq. 29) */
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_PAPER_A, &cfg);
    nsm_ctrl_init(&c, &cfg);
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    meas(&m, 0.1, 1.2, 0.8, -0.5);
    double x[2] = {0.5, 0.0}, v[2] = {0.0, 0.25}, a[2] = {-0.6, 0.0};
    ref(&r, x, v, a);
    c.started = 1;
    nsm_ctrl_step(&c, &m, &r, 1000u, &o);
    for (int i = 0; i < 2; i++) {
        double sq = tu_d(o.sq_rad_s.v[i]);
        double xin[4] = {nsm_acc_to_double(m.q_rad.v[i]), tu_d(m.qd_rad_s.v[i]), tu_d(o.qr_dot_rad_s.v[i]),
                         tu_d(o.qdd_cont_rad_s2.v[i])};
        double y = 0;
        for (int k = 0; k < 4; k++) {
            double expect = -75.0 * xin[k] * sq * 1e-3;
            TEST_ASSERT_DOUBLE_WITHIN(fabs(expect) * TU_TOL(1e-4, 2e-2) + 1e-6, expect, nsm_acc_to_double(c.w[i][k]));
            y += xin[k] * nsm_acc_to_double(c.w[i][k]);
        }
        TU_ASSERT_ABOVE(fabs(sq), 1e-3);
        TEST_ASSERT_TRUE(y * sq < 0);
    }
}

static void test_ctrl_sigma_integrates_sign_of_se(void)
{
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_PAPER_B, &cfg); /* sigma' = sgn(S_e) */
    nsm_ctrl_init(&c, &cfg);
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    double x[2] = {0.5 + 0.35 * cos(0.9), 0.35 * sin(0.9)}, v[2] = {0, 0}, a[2] = {0, 0};
    ref(&r, x, v, a); /* at the arm's position: no saturation */
    meas(&m, 0.0, 0.9, 0.0, 0.0);
    nsm_ctrl_step(&c, &m, &r, 1000u, &o); /* t0: S_e = 0, sgn(0) = 0 */
    TEST_ASSERT_DOUBLE_WITHIN(1e-9, 0.0, nsm_acc_to_double(c.sigma[1]));
    meas(&m, 0.0, 0.9, 0.05, 0.0);        /* moving +y: S_e_y > 0 */
    for (int k = 0; k < 9; k++) nsm_ctrl_step(&c, &m, &r, 1000u, &o);
    TEST_ASSERT_EQUAL_UINT(0u, o.flags);
    TU_ASSERT_ABOVE(tu_d(o.se_m_s.v[1]), 0.0);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.009, nsm_acc_to_double(c.sigma[1]));
}

static void test_ctrl_saturates_torque_and_freezes_integrators(void)
{
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    nsm_ctrl_init(&c, &cfg);
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    double x[2] = {0.6, 0.0}, v[2] = {0, 0}, a[2] = {0, 0};
    ref(&r, x, v, a);
    meas(&m, 0.0, 0.9, 0.0, 0.0);
    nsm_ctrl_step(&c, &m, &r, 1000u, &o);
    nsm_ctrl before = c;
    meas(&m, 0.0, 0.9, 5.0, -5.0); /* a large velocity error: saturates */
    for (int k = 0; k < 1000; k++) {
        nsm_ctrl_step(&c, &m, &r, 1000u, &o);
        TEST_ASSERT_TRUE(o.flags & (NSM_CTRL_SAT_J1 | NSM_CTRL_SAT_J2));
    }
    TU_ASSERT_BELOW(fabs(tu_d(o.tau_Nm.v[0])), 50.0 + 1e-3);
    TU_ASSERT_BELOW(fabs(tu_d(o.tau_Nm.v[1])), 20.0 + 1e-3);
    /* 1 s of saturation: sigma and the weights did not move */
    TEST_ASSERT_TRUE(memcmp(c.sigma, before.sigma, sizeof c.sigma) == 0);
    TEST_ASSERT_TRUE(memcmp(c.w, before.w, sizeof c.w) == 0);
}

static void test_ctrl_singular_estimated_jacobian_gives_zero_torque(void)
{
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    nsm_ctrl_init(&c, &cfg);
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    double x[2] = {0.84, 0.0}, v[2] = {0.1, 0}, a[2] = {0, 0};
    ref(&r, x, v, a);
    meas(&m, 0.1, 0.02, 1.0, 1.0); /* stretched out: sin q2 = 0.02 < 0.05 */
    TEST_ASSERT_EQUAL_INT(NSM_ERR_SINGULAR, nsm_ctrl_step(&c, &m, &r, 1000u, &o));
    TEST_ASSERT_TRUE(o.flags & NSM_CTRL_SINGULAR);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, tu_d(o.tau_Nm.v[0]));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, tu_d(o.tau_Nm.v[1]));
}

static void test_ctrl_theorem1_regressor_reproduces_inverse_dynamics(void)
{
    /* With theta at the true parameters and Gamma = 0, Y_r theta - K_d S_q + K_d S_q
     * equals H qr_ddot + C qr_dot + g of the independent arm model. */
    arm_params p;
    arm_model_table1(&p);
    p.g_m_s2 = 9.81;
    double th[5] = {p.i1_kgm2 + p.m1_kg * p.lc1_m * p.lc1_m + p.i2_kgm2 + p.m2_kg * (p.l1_m * p.l1_m + p.lc2_m * p.lc2_m),
                    p.m2_kg * p.l1_m * p.lc2_m, p.i2_kgm2 + p.m2_kg * p.lc2_m * p.lc2_m,
                    (p.m1_kg * p.lc1_m + p.m2_kg * p.l1_m) * 9.81, p.m2_kg * p.lc2_m * 9.81};
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_PAPER_A, &cfg);
    cfg.law = NSM_LAW_ADAPTIVE;
    cfg.gamma_theta = 0;
    cfg.kd[0] = cfg.kd[1] = 0;
    cfg.tau_max_Nm[0] = cfg.tau_max_Nm[1] = tu_r(30000.0);
    nsm_ctrl_init(&c, &cfg);
    for (int k = 0; k < 5; k++) c.theta[k] = nsm_acc_from_double(th[k]);
    uint64_t rng = 7;
    double worst = 0;
    for (int it = 0; it < 100; it++) {
        double q[2] = {tu_uniform(&rng, -1, 1), tu_uniform(&rng, 0.6, 2.2)};
        double qd[2] = {tu_uniform(&rng, -1.5, 1.5), tu_uniform(&rng, -1.5, 1.5)};
        nsm_meas m;
        nsm_traj_sample r;
        nsm_ctrl_out o;
        meas(&m, q[0], q[1], qd[0], qd[1]);
        double x[2] = {tu_uniform(&rng, 0.4, 0.6), 0.0}, v[2] = {0.1, 0.2}, a[2] = {0.3, -0.4};
        ref(&r, x, v, a);
        nsm_ctrl_step(&c, &m, &r, 1000u, &o);
        double h[2][2], cqd_unused[2], g[2];
        arm_model_terms(&p, q, qd, h, cqd_unused, g);
        /* C(q, qd) qr_dot for the 2-link arm */
        double b = p.m2_kg * p.l1_m * p.lc2_m, hh = -b * sin(q[1]);
        double vr[2] = {tu_d(o.qr_dot_rad_s.v[0]), tu_d(o.qr_dot_rad_s.v[1])};
        double ar[2] = {tu_d(o.qdd_cont_rad_s2.v[0]), tu_d(o.qdd_cont_rad_s2.v[1])};
        double cv[2] = {hh * qd[1] * vr[0] + hh * (qd[0] + qd[1]) * vr[1], -hh * qd[0] * vr[0]};
        for (int i = 0; i < 2; i++) {
            double expect = h[i][0] * ar[0] + h[i][1] * ar[1] + cv[i] + g[i];
            worst = fmax(worst, fabs(tu_d(o.tau_Nm.v[i]) - expect));
        }
    }
    TU_ASSERT_BELOW(worst, TU_TOL(1e-4, 2e-2));
}

static void test_ctrl_gravity_estimate_adds_the_gravity_regressor(void)
{
    /* With theta_g set and its rate 0, the NSMC torque is the one without it plus
     * g1 cos q1 + g2 cos(q1 + q2) (joint 1) and g2 cos(q1 + q2) (joint 2). */
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    cfg.tau_max_Nm[0] = cfg.tau_max_Nm[1] = tu_r(30000.0);
    nsm_ctrl c0;
    nsm_ctrl_init(&c0, &cfg);
    cfg.settle_s = tu_r(1.0); /* turns the gravity term on; the rate stays 0 */
    nsm_ctrl_init(&c, &cfg);
    const double g1 = 39.4, g2 = 5.9;
    c.theta_g[0] = nsm_acc_from_double(g1);
    c.theta_g[1] = nsm_acc_from_double(g2);
    uint64_t rng = 11;
    double worst = 0;
    for (int it = 0; it < 50; it++) {
        double q[2] = {tu_uniform(&rng, -1.2, 1.2), tu_uniform(&rng, 0.6, 2.2)};
        double qd[2] = {tu_uniform(&rng, -1, 1), tu_uniform(&rng, -1, 1)};
        nsm_meas m;
        nsm_traj_sample r;
        nsm_ctrl_out o, o0;
        meas(&m, q[0], q[1], qd[0], qd[1]);
        double x[2] = {tu_uniform(&rng, 0.4, 0.6), 0.05}, v[2] = {0.1, -0.1}, a[2] = {0.2, 0.1};
        ref(&r, x, v, a);
        nsm_ctrl_step(&c, &m, &r, 1000u, &o);
        nsm_ctrl_step(&c0, &m, &r, 1000u, &o0);
        double gq[2] = {g1 * cos(q[0]) + g2 * cos(q[0] + q[1]), g2 * cos(q[0] + q[1])};
        for (int i = 0; i < 2; i++) worst = fmax(worst, fabs(tu_d(o.tau_Nm.v[i]) - tu_d(o0.tau_Nm.v[i]) - gq[i]));
    }
    TU_ASSERT_BELOW(worst, TU_TOL(1e-4, 5e-3));
    /* and theta_g did not move: its rate is 0 */
    TEST_ASSERT_DOUBLE_WITHIN(1e-5, g1, nsm_acc_to_double(c.theta_g[0]));
}

static void test_ctrl_settle_learns_the_gravity_of_the_arm_model(void)
{
    /* The gravity settle against the independent arm model in a vertical plane, with a 1 ms
     * transport delay: from theta_g = 0 the arm sags, then comes back to q0 while theta_g
     * reaches the model's g1 = (m1 lc1 + m2 l1) g and g2 = m2 lc2 g. */
    arm_params p;
    arm_model_table1(&p);
    p.g_m_s2 = 9.81;
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    nsm_ctrl_init(&c, &cfg);
    arm_state st = {{-0.7, 1.6}, {0, 0}};
    nsm_wvec2 q0;
    q0.v[0] = nsm_acc_from_double(st.q[0]);
    q0.v[1] = nsm_acc_from_double(st.q[1]);
    double tau[2] = {0, 0}, sag = 0;
    for (int k = 0; k < 3000; k++) {
        nsm_meas m;
        nsm_ctrl_out o;
        meas(&m, st.q[0], st.q[1], st.qd[0], st.qd[1]);
        arm_model_step(&p, &st, tau, 1e-3, 4); /* the torque of the last step acts now: one tick of delay */
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_settle_step(&c, &m, &q0, 1000u, &o));
        tau[0] = tu_d(o.tau_Nm.v[0]);
        tau[1] = tu_d(o.tau_Nm.v[1]);
        sag = fmax(sag, fmax(fabs(st.q[0] + 0.7), fabs(st.q[1] - 1.6)));
    }
    double g1 = (p.m1_kg * p.lc1_m + p.m2_kg * p.l1_m) * 9.81, g2 = p.m2_kg * p.lc2_m * 9.81;
    TEST_ASSERT_DOUBLE_WITHIN(0.01 * g1, g1, nsm_acc_to_double(c.theta_g[0]));
    TEST_ASSERT_DOUBLE_WITHIN(0.01 * g2 + 0.05, g2, nsm_acc_to_double(c.theta_g[1]));
    TU_ASSERT_BELOW(fabs(st.q[0] + 0.7), 1e-3);
    TU_ASSERT_BELOW(fabs(st.q[1] - 1.6), 1e-3);
    TU_ASSERT_BELOW(sag, 0.05); /* rad: the PD catches the fall within 3 degrees */
}

static void test_ctrl_joint_step_is_the_settle_pd_on_the_joint_reference_and_brings_the_arm_there(void)
{
    /* one step against the formula tau = -K_p (q - q_r) - K_v (qdot - qdot_r) (no gravity estimate yet); then the
     * recovery's return on the independent arm model (horizontal plane, 1 ms delay): from a coasting arm to a joint
     * target 0.6 rad away along nsm_traj_move_from, at rest there within 2 mrad after a 0.2 s hold */
    arm_params p;
    arm_model_table1(&p);
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    nsm_ctrl_init(&c, &cfg);
    nsm_meas m;
    nsm_ctrl_out o;
    nsm_traj_sample r;
    double qr[2] = {-0.5, 2.0}, vr[2] = {0.1, -0.2}, a0[2] = {0, 0};
    ref(&r, qr, vr, a0);
    meas(&m, -0.5 + 0.002, 2.0 - 0.004, 0.3, 0.1);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_joint_step(&c, &m, &r, 1000u, &o));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-4, 2e-3), -1000.0 * 0.002 - 60.0 * 0.2, tu_d(o.tau_Nm.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-4, 2e-3), -150.0 * -0.004 - 8.0 * 0.3, tu_d(o.tau_Nm.v[1]));
    arm_state st = {{-0.556, 2.064}, {-0.267, 0.751}};
    nsm_traj tr;
    nsm_vec2 q0 = {{tu_r(st.q[0]), tu_r(st.q[1])}}, v0 = {{tu_r(st.qd[0]), tu_r(st.qd[1])}};
    nsm_vec2 q1 = {{tu_r(-0.56), tu_r(1.43)}};
    nsm_traj_move_from(&tr, &q0, &v0, &q1, 500000u);
    double tau[2] = {0, 0}, peak = 0;
    for (int k = 0; k < 700; k++) {
        meas(&m, st.q[0], st.q[1], st.qd[0], st.qd[1]);
        arm_model_step(&p, &st, tau, 1e-3, 4);
        nsm_traj_eval(&tr, (uint64_t)k * 1000u, &r);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_joint_step(&c, &m, &r, 1000u, &o));
        tau[0] = tu_d(o.tau_Nm.v[0]);
        tau[1] = tu_d(o.tau_Nm.v[1]);
        peak = fmax(peak, fmax(fabs(tau[0]) / 50.0, fabs(tau[1]) / 20.0));
    }
    TU_ASSERT_BELOW(fabs(st.q[0] + 0.56), 2e-3);
    TU_ASSERT_BELOW(fabs(st.q[1] - 1.43), 2e-3);
    TU_ASSERT_BELOW(fabs(st.qd[0]) + fabs(st.qd[1]), 0.05); /* from 1.0 rad/s */
    TU_ASSERT_BELOW(peak, 1.0);                             /* below the torque limits throughout */
}

static void test_ctrl_jt_pd_is_jacobian_transpose_of_cartesian_force(void)
{
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    cfg.law = NSM_LAW_JT_PD;
    nsm_ctrl_init(&c, &cfg);
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    double q[2] = {0.3, 1.1};
    meas(&m, q[0], q[1], 0.0, 0.0);
    double xe[2] = {0.5 * cos(0.3) + 0.35 * cos(1.4), 0.5 * sin(0.3) + 0.35 * sin(1.4)};
    double x[2] = {xe[0] - 0.001, xe[1] + 0.002}, v[2] = {0, 0}, a[2] = {0, 0};
    ref(&r, x, v, a);
    nsm_ctrl_step(&c, &m, &r, 1000u, &o);
    double f[2] = {-2000 * 0.001, -2000 * -0.002};
    double t1 = (-0.5 * sin(0.3) - 0.35 * sin(1.4)) * f[0] + (0.5 * cos(0.3) + 0.35 * cos(1.4)) * f[1];
    double t2 = -0.35 * sin(1.4) * f[0] + 0.35 * cos(1.4) * f[1];
    /* fixed: the Q15.16 link lengths are off by up to 7.6e-6 m, times K_p = 2000 N/m */
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-4, 1e-2), t1, tu_d(o.tau_Nm.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-4, 1e-2), t2, tu_d(o.tau_Nm.v[1]));
}

/* tau of NSM_LAW_PD (-K_d S_q, no integrator) for the measurement (q, qd) at rest on the reference */
static double pd_tau1(nsm_ctrl *cc, double qd1)
{
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o;
    double q[2] = {0.3, 1.4};
    double x[2] = {0.5 * cos(q[0]) + 0.35 * cos(q[0] + q[1]), 0.5 * sin(q[0]) + 0.35 * sin(q[0] + q[1])};
    double z[2] = {0, 0};
    meas(&m, q[0], q[1], qd1, 0.0);
    ref(&r, x, z, z);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_step(cc, &m, &r, 1000u, &o));
    return tu_d(o.tau_Nm.v[0]);
}

static void test_ctrl_velocity_filter_follows_an_acceleration_and_attenuates_noise(void)
{
    /* vel_lpf = 60 rad/s on the PD law (tau = -K_d S_q, memoryless but for the filter): on a velocity ramp of
     * 2 rad/s^2 the filtered velocity has no lag once settled (a first-order low-pass would lag by
     * 2 / 60 = 33 mrad/s, 0.61 N m through K_d 18.4), and a +-0.1 rad/s alternation at 500 Hz (the noise
     * of a coarse encoder) comes through at the filter's gain at z = -1, (2a - b) / (4 - 2a - b) = 0.063 with
     * a = 2 w dt, b = w^2 dt^2 (the filter is (a + (b - a) z^-1) / (1 - (2 - a - b) z^-1 + (1 - a) z^-2)). */
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    cfg.law = NSM_LAW_PD;
    nsm_ctrl c0;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c0, &cfg));
    cfg.vel_lpf_rad_s = tu_r(60.0);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
    double worst_ramp = 0;
    for (int k = 0; k < 400; k++) {
        double qd = 0.2 + 2.0 * 1e-3 * k;
        double d = pd_tau1(&c, qd) - pd_tau1(&c0, qd);
        if (k >= 300) worst_ramp = fmax(worst_ramp, fabs(d));
    }
    TU_ASSERT_BELOW(worst_ramp, TU_TOL(2e-3, 2e-2)); /* N m: K_d 18.4 x 0.1 / 1.1 mrad/s */
    double w = 60.0, dt = 1e-3, a = 2 * w * dt, b = w * w * dt * dt;
    double gain_nyq = (2 * a - b) / (4 - 2 * a - b);
    double amp = 0;
    for (int k = 0; k < 600; k++) {
        double n = (k % 2 == 0) ? 0.1 : -0.1;
        double d = pd_tau1(&c, 0.5 + n) - pd_tau1(&c0, 0.5);
        if (k >= 500) amp = fmax(amp, fabs(d));
    }
    double kd1 = 18.4;
    TEST_ASSERT_DOUBLE_WITHIN(0.2 * kd1 * 0.1 * gain_nyq + TU_TOL(1e-3, 1e-2), kd1 * 0.1 * gain_nyq, amp);
    TU_ASSERT_BELOW(amp, 0.08 * kd1 * 0.1); /* at most 8 % of the unfiltered noise torque */
}

static void test_ctrl_coarse_encoder_schedule_halves_the_velocity_gains(void)
{
    /* The envelope preset with enc_cpr <= coarse_cpr (2^17) runs alpha, lambda x 0.5 and vel_lpf 60 rad/s;
     * a 2^20 encoder and every paper / tuned preset keep their gains; an unknown one (0) is taken as coarse. */
    nsm_ctrl_config cfg;
    const uint32_t cprs[4] = {65536u, 131072u, 131073u, 1048576u};
    const int coarse[4] = {1, 1, 0, 0};
    for (int i = 0; i < 4; i++) {
        nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
        cfg.enc_cpr = cprs[i];
        cfg.drive_vel_bw_rad_s = tu_r(1000.0); /* the drives' PLL: the velocity filter applies from 600 rad/s */
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
        TEST_ASSERT_EQUAL_INT(coarse[i], nsm_ctrl_encoder_is_coarse(&cfg));
        double f = coarse[i] ? 0.5 : 1.0;
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 51.2 * f, tu_d(c.cfg.alpha[0]));
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 51.2 * f, tu_d(c.cfg.alpha[1]));
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 34.4 * f, tu_d(c.cfg.lambda));
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, coarse[i] ? 60.0 : 0.0, tu_d(c.cfg.vel_lpf_rad_s));
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 18.4, tu_d(c.cfg.kd[0]));  /* K_d is not scheduled */
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 51.2, tu_d(cfg.alpha[0])); /* the caller's copy is untouched */
    }
    /* a drive estimate slower than coarse_pll_min (a 300 rad/s PLL) or unknown: the gains halved, no filter on top
     * (two lags: the 2^16 + PLL 300 corner oscillated at k = 0.1 with it) */
    const double bws[3] = {300.0, 599.0, 0.0};
    for (int i = 0; i < 3; i++) {
        nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
        cfg.enc_cpr = 65536u;
        cfg.drive_vel_bw_rad_s = tu_r(bws[i]);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 25.6, tu_d(c.cfg.alpha[0]));
        TEST_ASSERT_DOUBLE_WITHIN(1e-3, 0.0, tu_d(c.cfg.vel_lpf_rad_s));
    }
    /* an unknown encoder (enc_cpr 0, the board's default) gets the coarse gains: the safe side */
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.enc_cpr = 0u;
    TEST_ASSERT_EQUAL_INT(1, nsm_ctrl_encoder_is_coarse(&cfg));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 25.6, tu_d(c.cfg.alpha[0]));
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    cfg.enc_cpr = 0u;
    TEST_ASSERT_EQUAL_INT(0, nsm_ctrl_encoder_is_coarse(&cfg)); /* no schedule in the paper's law's presets */
    for (int p = 0; p < NSM_PRESET_COUNT; p++) {
        if (p == NSM_PRESET_ENVELOPE) continue;
        nsm_ctrl_preset((nsm_preset)p, &cfg);
        cfg.enc_cpr = 65536u;
        TEST_ASSERT_EQUAL_INT(0, nsm_ctrl_encoder_is_coarse(&cfg));
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
        TEST_ASSERT_EQUAL_MEMORY(&cfg.alpha, &c.cfg.alpha, sizeof cfg.alpha);
        TEST_ASSERT_EQUAL_MEMORY(&cfg.lambda, &c.cfg.lambda, sizeof cfg.lambda);
    }
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.coarse_scale = 0;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
    cfg.coarse_scale = tu_r(1.5);
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.vel_lpf_rad_s = tu_r(600.0);
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.coarse_vel_lpf_rad_s = tu_r(600.0);
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
}

/* The smaller of the two joints' learned torque shares of the last output, |nn| / (|nn| + |K_d S_q| + 0.01 N m)
 * (an independent computation of what nsmc_ki_schedule compares with ki_share). */
static double learned_share(const nsm_ctrl_config *cfg, const nsm_ctrl_out *o)
{
    double share = 1.0;
    for (int i = 0; i < 2; i++) {
        double nn = fabs(tu_d(o->nn_Nm.v[i])), kdsq = fabs(tu_d(cfg->kd[i]) * tu_d(o->sq_rad_s.v[i]));
        share = fmin(share, nn / (nn + kdsq + 0.01));
    }
    return share;
}

/* A constant state with the weights w1 (joint 1's qdot weight) and w2 (joint 2's): S_d = 0, K_i = 0 and Gamma = 0
 * so that every step is the same; n steps of 1 ms. */
static void run_constant_share(double w1, double w2, int n, nsm_ctrl_out *o)
{
    nsm_meas m;
    nsm_traj_sample r;
    double x[2] = {0.5 + 0.35 * cos(0.9), 0.35 * sin(0.9)}, v[2] = {0, 0}, a[2] = {0, 0};
    ref(&r, x, v, a); /* at the arm's position, at rest: qr_dot = 0, S_q = qdot */
    meas(&m, 0.0, 0.9, 0.1, -0.1);
    c.w[0][1] = nsm_acc_from_double(w1);
    c.w[1][1] = nsm_acc_from_double(w2);
    for (int k = 0; k < n; k++) {
        c.started = 1;
        c.sd[0] = c.sd[1] = 0;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_step(&c, &m, &r, 1000u, o));
        TEST_ASSERT_EQUAL_UINT(0u, o->flags);
    }
}

static void test_ctrl_ki_schedule_follows_the_learned_torque_share_and_never_falls(void)
{
    /* The envelope preset starts at K_i x ki_early (0.33). With the ADALINE carrying 30 % of joint 1's torque (below
     * ki_share, 0.4) the factor stays; at 60 % / 80 % it ramps to 1 over ki_ramp_s (2 s: (1 - 0.33) / 2000 per 1 ms
     * step) once the filtered shares pass 0.4; a ramp begun goes on when the share falls, and nsm_ctrl_reset starts
     * it again. Every other preset: 1. */
    nsm_ctrl_config cfg;
    nsm_ctrl_out o;
    for (int p = 0; p < NSM_PRESET_COUNT; p++) {
        nsm_ctrl_preset((nsm_preset)p, &cfg);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
        TEST_ASSERT_DOUBLE_WITHIN(1e-4, p == NSM_PRESET_ENVELOPE ? 0.33 : 1.0, tu_d(nsm_ctrl_ki_factor(&c)));
    }
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.ki[0] = cfg.ki[1] = 0;
    cfg.gamma = 0;
    cfg.kappa = 0;
    cfg.khat_rate = 0;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
    /* |K_d S_q| = 1.84 / 0.182 N m (qdot 0.1 / -0.1 rad/s); nn = 0.793 / 0.288 N m: shares 0.30 / 0.60 */
    run_constant_share(7.93, -2.88, 8000, &o);
    TEST_ASSERT_DOUBLE_WITHIN(0.01, 0.30, learned_share(&cfg, &o)); /* the construction */
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.33, tu_d(nsm_ctrl_ki_factor(&c)));
    /* shares 0.60 / 0.80: joint 1's filtered |nn| climbs from 0.79 to the 1.23 N m of a 0.4 share in 0.25 s (its 1 s
     * filter: 1 - exp(-t) = 0.224), then 1050 steps of the ramp */
    run_constant_share(27.6, -7.68, 1300, &o);
    TEST_ASSERT_DOUBLE_WITHIN(0.01, 0.60, learned_share(&cfg, &o));
    double f = tu_d(nsm_ctrl_ki_factor(&c)), step = (1.0 - 0.33) / 2000.0;
    TEST_ASSERT_TRUE(f > 0.33 + 900 * step && f < 0.33 + 1100 * step);
    /* the share falls to 0 (no weights): the ramp goes on, to 1 exactly, and stays */
    run_constant_share(0.0, 0.0, 1200, &o);
    TEST_ASSERT_DOUBLE_WITHIN(2 * step + TU_TOL(1e-6, 2e-4), fmin(1.0, f + 1200 * step), tu_d(nsm_ctrl_ki_factor(&c)));
    run_constant_share(0.0, 0.0, 2000, &o);
    TEST_ASSERT_EQUAL_INT(NSM_ONE, nsm_ctrl_ki_factor(&c));
    /* reset (W = 0): back to ki_early; a share of 0 keeps it there */
    nsm_ctrl_reset(&c);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.33, tu_d(nsm_ctrl_ki_factor(&c)));
    run_constant_share(0.0, 0.0, 3000, &o);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.33, tu_d(nsm_ctrl_ki_factor(&c)));
    /* the configuration check */
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.ki_early = 0;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
    cfg.ki_early = tu_r(1.5);
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.ki_share = NSM_ONE;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.ki_ramp_s = 0;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_ctrl_config_check(&cfg));
}

static void test_ctrl_ki_schedule_scales_the_rate_of_sigma(void)
{
    /* Two envelope controllers, ki_early 0.5 and 1 (off), the same steps with S_e > 0 and W = 0 (share 0): sigma
     * integrates at half the rate in the first; K_i sigma's derivative in qdd_cont follows (the x part of
     * qdd_cont differs by K_i (1 - 0.5) tanh(lambda S_e) in Cartesian space, seen through Jh^-1). */
    nsm_ctrl_config cfg;
    nsm_ctrl c2;
    nsm_meas m;
    nsm_traj_sample r;
    nsm_ctrl_out o, o2;
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg);
    cfg.ki_early = tu_r(0.5);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c, &cfg));
    cfg.ki_early = NSM_ONE;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_init(&c2, &cfg));
    double x[2] = {0.5 + 0.35 * cos(0.9), 0.35 * sin(0.9)}, v[2] = {0, 0}, a[2] = {0, 0};
    ref(&r, x, v, a);
    meas(&m, 0.0, 0.9, 0.0, 0.0);
    nsm_ctrl_step(&c, &m, &r, 1000u, &o);
    nsm_ctrl_step(&c2, &m, &r, 1000u, &o2);
    meas(&m, 0.0, 0.9, 0.05, 0.0); /* moving: S_e != 0 */
    for (int k = 0; k < 20; k++) {
        nsm_ctrl_step(&c, &m, &r, 1000u, &o);
        nsm_ctrl_step(&c2, &m, &r, 1000u, &o2);
        TEST_ASSERT_EQUAL_UINT(0u, o.flags | o2.flags);
    }
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.5, tu_d(nsm_ctrl_ki_factor(&c)));
    double s1 = nsm_acc_to_double(c.sigma[1]), s2 = nsm_acc_to_double(c2.sigma[1]);
    TU_ASSERT_ABOVE(fabs(s2), 1e-3);
    TEST_ASSERT_DOUBLE_WITHIN(fabs(s2) * TU_TOL(1e-5, 1e-2), 0.5 * s2, s1);
    TEST_ASSERT_DOUBLE_WITHIN(fabs(nsm_acc_to_double(c2.sigma[0])) * TU_TOL(1e-5, 1e-2) + 1e-7,
                              0.5 * nsm_acc_to_double(c2.sigma[0]), nsm_acc_to_double(c.sigma[0]));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_ctrl_presets_hold_table_2_values);
    RUN_TEST(test_ctrl_config_check_rejects_bad_values);
    RUN_TEST(test_ctrl_nsmc_step_matches_double_reference_on_state_grid);
    RUN_TEST(test_ctrl_first_step_has_no_reaching_phase);
    RUN_TEST(test_ctrl_remark7_ki_zero_sd_zero_gives_plain_nominal_reference);
    RUN_TEST(test_ctrl_weight_update_descends_the_lyapunov_function);
    RUN_TEST(test_ctrl_sigma_integrates_sign_of_se);
    RUN_TEST(test_ctrl_saturates_torque_and_freezes_integrators);
    RUN_TEST(test_ctrl_singular_estimated_jacobian_gives_zero_torque);
    RUN_TEST(test_ctrl_theorem1_regressor_reproduces_inverse_dynamics);
    RUN_TEST(test_ctrl_jt_pd_is_jacobian_transpose_of_cartesian_force);
    RUN_TEST(test_ctrl_gravity_estimate_adds_the_gravity_regressor);
    RUN_TEST(test_ctrl_settle_learns_the_gravity_of_the_arm_model);
    RUN_TEST(test_ctrl_velocity_filter_follows_an_acceleration_and_attenuates_noise);
    RUN_TEST(test_ctrl_coarse_encoder_schedule_halves_the_velocity_gains);
    RUN_TEST(test_ctrl_joint_step_is_the_settle_pd_on_the_joint_reference_and_brings_the_arm_there);
    RUN_TEST(test_ctrl_ki_schedule_follows_the_learned_torque_share_and_never_falls);
    RUN_TEST(test_ctrl_ki_schedule_scales_the_rate_of_sigma);
    return UNITY_END();
}
