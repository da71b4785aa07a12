/* Unity tests of user paths (nsm_path): the upload format built into segments, every refusal reason at
 * a path just inside and just outside its limit (the limits computed independently here), and the
 * application taking a checked path in place of the paper's circle. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "arm_model.h"
#include "nsm_app.h"
#include "nsm_path.h"
#include "test_util.h"
#include "unity.h"

static nsm_app_config cfg;
static nsm_path_limits lim;
static const double PI = 3.14159265358979323846;

void setUp(void)
{
    nsm_app_default_config(&cfg);
    /* the paper's 90% case: estimated links 0.1 x the true ones (k = 0.1, |1 - k| = 0.9) */
    cfg.ctrl.geom_est.l1_m = nsm_mul(cfg.ctrl.geom_nominal.l1_m, tu_r(0.1));
    cfg.ctrl.geom_est.l2_m = nsm_mul(cfg.ctrl.geom_nominal.l2_m, tu_r(0.1));
    nsm_app_path_limits(&cfg, &lim);
}

void tearDown(void) {}

static nsm_path circle(double cx, double cy, double r, double period_s, int dir)
{
    nsm_path p;
    memset(&p, 0, sizeof p);
    p.type = NSM_PATH_CIRCLE;
    p.a_m.v[0] = tu_r(cx);
    p.a_m.v[1] = tu_r(cy);
    p.radius_m = tu_r(r);
    p.period_us = (uint32_t)llround(period_s * 1e6);
    p.dir = dir;
    return p;
}

static nsm_path segment(uint32_t type, double x0, double y0, double x1, double y1, double v, double a)
{
    nsm_path p;
    memset(&p, 0, sizeof p);
    p.type = type;
    p.a_m.v[0] = tu_r(x0);
    p.a_m.v[1] = tu_r(y0);
    p.b_m.v[0] = tu_r(x1);
    p.b_m.v[1] = tu_r(y1);
    p.v_max_m_s = tu_r(v);
    p.a_max_m_s2 = tu_r(a);
    return p;
}

static nsm_path_reason check(const nsm_path *p, const nsm_path_limits *l)
{
    nsm_traj tr;
    nsm_path_reason r = nsm_path_build(p, &tr);
    return r != NSM_PATH_OK ? r : nsm_path_check(&tr, l);
}

static void test_path_the_paper_circle_passes_with_the_tuned_gains(void)
{
    nsm_path p = circle(0.5, 0.0, 0.1, 2.5, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
    p.dir = -1;
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
}

static void test_path_bad_arguments_are_refused(void)
{
    nsm_path p = circle(0.5, 0.0, 0.0, 2.5, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_BAD_ARG, check(&p, &lim));
    p = circle(0.5, 0.0, 0.1, 0.05, 1); /* 50 ms per lap */
    TEST_ASSERT_EQUAL_INT(NSM_PATH_BAD_ARG, check(&p, &lim));
    p = circle(0.5, 0.0, 0.1, 2.5, 1);
    p.a_m.v[0] = nsm_from_float(NAN);
    if (TU_FIXED) {
        TEST_ASSERT_NOT_EQUAL(NSM_PATH_OK, check(&p, &lim)); /* fixed: NaN saturates, off the workspace */
    } else {
        TEST_ASSERT_EQUAL_INT(NSM_PATH_BAD_ARG, check(&p, &lim));
    }
    p.type = 9u;
    TEST_ASSERT_EQUAL_INT(NSM_PATH_BAD_ARG, check(&p, &lim));
    p = segment(NSM_PATH_LINE, 0.5, 0.0, 0.5, 0.0, 0.1, 1.0); /* zero length */
    TEST_ASSERT_EQUAL_INT(NSM_PATH_BAD_ARG, check(&p, &lim));
    p = segment(NSM_PATH_P2P, 0.4, 0.0, 0.6, 0.0, 0.0, 1.0);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_BAD_ARG, check(&p, &lim));
    TEST_ASSERT_EQUAL_STRING("BAD_ARG", nsm_path_reason_name(NSM_PATH_BAD_ARG));
    TEST_ASSERT_EQUAL_STRING("ENVELOPE", nsm_path_reason_name(NSM_PATH_ENVELOPE));
}

static void test_path_workspace_is_exact_for_circles_and_segments(void)
{
    /* r_max 0.82 less the 0.06 margin: a circle reaching 0.75 passes, 0.77 does not */
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.76, tu_d(lim.r_max_m));
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.25, tu_d(lim.r_min_m));
    nsm_path p = circle(0.65, 0.0, 0.1, 2.5, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
    p = circle(0.67, 0.0, 0.1, 2.5, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_WORKSPACE, check(&p, &lim));
    /* r_min 0.2 plus the 0.05 margin: a line passing 0.26 from the shoulder passes, 0.24 does not (its ends at 0.5) */
    p = segment(NSM_PATH_LINE, 0.26, -0.42, 0.26, 0.42, 0.2, 0.5);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
    p = segment(NSM_PATH_LINE, 0.24, -0.43, 0.24, 0.43, 0.2, 0.5);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_WORKSPACE, check(&p, &lim));
    TEST_ASSERT_EQUAL_STRING("WORKSPACE", nsm_path_reason_name(NSM_PATH_WORKSPACE));
}

static void test_path_joint_limits_on_either_elbow_branch(void)
{
    /* a point at 45 degrees, 0.5 m out: q1 = pi/4 -+ beta, q2 = +-acos(...) */
    double l1 = tu_d(lim.geom.l1_m), l2 = tu_d(lim.geom.l2_m), r = 0.5;
    double c2 = (r * r - l1 * l1 - l2 * l2) / (2 * l1 * l2), q2 = acos(c2);
    double beta = atan2(l2 * sin(q2), l1 + l2 * cos(q2)), q1_down = PI / 4 - beta, q1_up = PI / 4 + beta;
    nsm_path p;
    memset(&p, 0, sizeof p);
    p.type = NSM_PATH_HOLD;
    p.a_m.v[0] = p.a_m.v[1] = tu_r(r / sqrt(2.0));
    p.period_us = 1000000u;
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
    /* only the elbow-down branch (q2 > 0) allowed, q1 just above its angle: still reachable there */
    nsm_path_limits l = lim;
    l.q_min_rad[1] = tu_r(0.1);
    l.q_min_rad[0] = tu_r(q1_down - 0.01);
    l.q_max_rad[0] = tu_r(q1_down + 0.01);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &l));
    l.q_min_rad[0] = tu_r(q1_down + 0.01); /* q1 window just past it: the point is outside on that branch */
    l.q_max_rad[0] = tu_r(q1_down + 0.05);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_JOINT_LIMIT, check(&p, &l));
    /* elbow up only (q2 < 0) with q1 around its own angle */
    l = lim;
    l.q_max_rad[1] = tu_r(-0.1);
    l.q_min_rad[0] = tu_r(q1_up - 0.01);
    l.q_max_rad[0] = tu_r(q1_up + 0.01);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &l));
    l.q_max_rad[1] = tu_r(-q2 - 0.01); /* |q2| must exceed its angle: not reachable */
    TEST_ASSERT_EQUAL_INT(NSM_PATH_JOINT_LIMIT, check(&p, &l));
}

static void test_path_joint_speed_limit_on_a_circle_around_the_shoulder(void)
{
    /* centre at the shoulder: q2 constant, q1 turns at w = 2 pi / T: the path's joint speed is exactly w;
     * the limit is qd_max / 2 = 5 rad/s, i.e. T = 2 pi / 5 = 1.2566 s */
    nsm_path_limits l = lim;
    l.q_min_rad[0] = tu_r(-10.0);
    l.q_max_rad[0] = tu_r(10.0);
    l.envelope = 0;
    l.tau_max_Nm[0] = l.tau_max_Nm[1] = tu_r(1000.0); /* the speed alone (the torque: the test below) */
    nsm_path p = circle(0.0, 0.0, 0.5, 1.30, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &l));
    p = circle(0.0, 0.0, 0.5, 1.22, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_TOO_FAST, check(&p, &l));
    /* with the shoulder's joint limits +-3.1 rad, the lap crosses q1 = pi: refused as a joint limit */
    p = circle(0.0, 0.0, 0.5, 2.0, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_JOINT_LIMIT, check(&p, &lim));
}

/* The peak joint torques of a circle, computed independently: the analytic arm model (Table 1 with a 2 kg payload,
 * gravity g_m_s2), elbow down, its inverse kinematics differentiated numerically at 2000 points of a lap. */
static void model_circle_torque(double cx, double cy, double r, double period_s, double g_m_s2, double peak[2])
{
    arm_params ap;
    const double h = 1e-4;
    arm_model_table1(&ap);
    ap.payload_kg = 2.0;
    ap.g_m_s2 = g_m_s2;
    peak[0] = peak[1] = 0.0;
    for (int k = 0; k < 2000; k++) {
        double t = period_s * k / 2000.0, q[3][2], hh[2][2], cqd[2], g[2], qd[2], qdd[2];
        for (int j = 0; j < 3; j++) {
            double ph = 2 * PI * (t + (j - 1) * h) / period_s, x[2] = {cx + r * cos(ph), cy + r * sin(ph)};
            TEST_ASSERT_TRUE(arm_model_ik(&ap, x, q[j]));
        }
        for (int i = 0; i < 2; i++) {
            qd[i] = (q[2][i] - q[0][i]) / (2 * h);
            qdd[i] = (q[2][i] - 2 * q[1][i] + q[0][i]) / (h * h);
        }
        arm_model_terms(&ap, q[1], qd, hh, cqd, g);
        for (int i = 0; i < 2; i++) {
            double tau = hh[i][0] * qdd[0] + hh[i][1] * qdd[1] + cqd[i] + g[i];
            peak[i] = fmax(peak[i], fabs(tau));
        }
    }
}

static void test_path_torque_is_the_inverse_dynamics_of_the_arm_model(void)
{
    /* the inertia constants and the torque of nsm_path_torque_peak against the arm model (2 kg payload), with and
     * without gravity (theta_g = (g1, g2) of the model: (m1 lc1 + m2' l1) g, m2' lc2' g) */
    arm_params ap;
    arm_model_table1(&ap);
    double m2 = ap.m2_kg + 2.0, lc2 = (ap.m2_kg * ap.lc2_m + 2.0 * ap.l2_m) / m2;
    double g_nm[2] = {(ap.m1_kg * ap.lc1_m + m2 * ap.l1_m) * 9.81, m2 * lc2 * 9.81};
    nsm_real g_r[2] = {tu_r(g_nm[0]), tu_r(g_nm[1])};
    double model[2];
    nsm_traj tr;
    nsm_vec2 peak;
    nsm_path p = circle(0.5, 0.0, 0.1, 0.8, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, nsm_path_build(&p, &tr));
    model_circle_torque(0.5, 0.0, 0.1, 0.8, 0.0, model);
    TEST_ASSERT_TRUE(nsm_path_torque_peak(&tr, &lim, 0, NULL, &peak));
    TEST_ASSERT_DOUBLE_WITHIN(0.02 * model[0], model[0], tu_d(peak.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(0.02 * model[1], model[1], tu_d(peak.v[1]));
    model_circle_torque(0.5, 0.0, 0.1, 0.8, 9.81, model);
    TEST_ASSERT_TRUE(nsm_path_torque_peak(&tr, &lim, 0, g_r, &peak));
    TEST_ASSERT_DOUBLE_WITHIN(0.02 * model[0], model[0], tu_d(peak.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(0.02 * model[1], model[1], tu_d(peak.v[1]));
}

static void test_path_torque_limit_refuses_a_circle_too_fast_for_the_motors(void)
{
    /* at k = 1 (no K_i condition) the circle's limit is the torque: the period at which the model's peak torque
     * reaches half a limit (bisection on the independent model), then the check just inside and just outside */
    double lo = 0.2, hi = 2.5;
    nsm_path_limits l;
    cfg.ctrl.geom_est = cfg.ctrl.geom_nominal;
    nsm_app_path_limits(&cfg, &l);
    for (int it = 0; it < 30; it++) {
        double mid = 0.5 * (lo + hi), pk[2];
        model_circle_torque(0.5, 0.0, 0.1, mid, 0.0, pk);
        if (pk[0] > 25.0 || pk[1] > 10.0)
            lo = mid;
        else
            hi = mid;
    }
    nsm_path p = circle(0.5, 0.0, 0.1, hi * 1.03, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &l));
    p = circle(0.5, 0.0, 0.1, hi * 0.97, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_TOO_FAST, check(&p, &l));
    /* the joint speed is not what limits it there: 2 pi / T_edge x 0.1 m / 0.3 m is far below 5 rad/s */
    TEST_ASSERT_TRUE(hi > 0.5);
}

static void test_path_envelope_is_the_k_i_condition(void)
{
    /* the paper's law (tuned, no k^): 0.9 r w^2 < K_i tanh(lambda alpha e_max), e_max 0.5 mm: with K_i 0.92 m/s^2,
     * lambda alpha = 34.4 x 51.2 1/m that is 0.650 m/s^2: r = 0.1 needs T > 2.338 s */
    double ki = tu_d(cfg.ctrl.ki[0]) * tanh(tu_d(cfg.ctrl.lambda) * tu_d(cfg.ctrl.alpha[0]) * 0.0005);
    double t_edge = 2 * PI / sqrt(ki / (0.9 * 0.1));
    TEST_ASSERT_DOUBLE_WITHIN(0.005, 2.338, t_edge);
    nsm_path p = circle(0.5, 0.0, 0.1, t_edge * 1.02, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
    p = circle(0.5, 0.0, 0.1, t_edge * 0.98, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_ENVELOPE, check(&p, &lim));
    /* the paper's gain set B (K_i = 0.01) cannot hold the paper's circle at 90% */
    nsm_app_config c = cfg;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_preset(NSM_PRESET_PAPER_B, &c.ctrl));
    c.ctrl.geom_est = cfg.ctrl.geom_est;
    nsm_path_limits lb;
    nsm_app_path_limits(&c, &lb);
    p = circle(0.5, 0.0, 0.1, 2.5, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_ENVELOPE, check(&p, &lb));
    /* a line: its ramp acceleration, per axis (along x only: y needs nothing) */
    p = segment(NSM_PATH_LINE, 0.4, 0.0, 0.6, 0.0, 0.2, ki / 0.9 * 1.05);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_ENVELOPE, check(&p, &lim));
    p = segment(NSM_PATH_LINE, 0.4, 0.0, 0.6, 0.0, 0.2, ki / 0.9 * 0.95);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
    /* a diagonal line accelerates both axes at once: each axis gets the share |u_i| of e_max, 0.9 a |u_i| < K_i
     * tanh(lambda alpha e_max |u_i|); for (0.55, -0.05) -> (0.45, 0.08) the y axis binds at 0.778 m/s^2, where the
     * error vector's norm is within e_max (0.488 mm; the per-axis bound let 0.911 m/s^2 pass: 0.61 mm) */
    {
        double ux = 0.1 / hypot(0.1, 0.13), uy = 0.13 / hypot(0.1, 0.13),
               g = tu_d(cfg.ctrl.lambda) * tu_d(cfg.ctrl.alpha[0]);
        double a_x = tu_d(cfg.ctrl.ki[0]) * tanh(g * 0.0005 * ux) / (0.9 * ux);
        double a_y = tu_d(cfg.ctrl.ki[1]) * tanh(g * 0.0005 * uy) / (0.9 * uy);
        double a_edge = fmin(a_x, a_y);
        double ex = atanh(0.9 * a_edge * ux / tu_d(cfg.ctrl.ki[0])) / g,
               ey = atanh(0.9 * a_edge * uy / tu_d(cfg.ctrl.ki[1])) / g;
        TEST_ASSERT_DOUBLE_WITHIN(0.003, 0.778, a_edge);
        TEST_ASSERT_TRUE(hypot(ex, ey) <= 0.0005);
        for (uint32_t type = NSM_PATH_LINE; type <= NSM_PATH_P2P; type++) {
            p = segment(type, 0.55, -0.05, 0.45, 0.08, 1.0, a_edge * 0.98);
            TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &lim));
            p = segment(type, 0.55, -0.05, 0.45, 0.08, 1.0, a_edge * 1.02);
            TEST_ASSERT_EQUAL_INT(NSM_PATH_ENVELOPE, check(&p, &lim));
        }
    }
    /* the envelope preset (online scale estimate k^): all of K_i, 0.9 r w^2 < 0.92, T > 1.965 s */
    nsm_app_config ce = cfg;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &ce.ctrl));
    ce.ctrl.geom_est = cfg.ctrl.geom_est;
    nsm_path_limits le;
    nsm_app_path_limits(&ce, &le);
    t_edge = 2 * PI / sqrt(tu_d(ce.ctrl.ki[0]) / (0.9 * 0.1));
    TEST_ASSERT_DOUBLE_WITHIN(0.005, 1.965, t_edge);
    p = circle(0.5, 0.0, 0.1, t_edge * 1.02, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &le));
    p = circle(0.5, 0.0, 0.1, t_edge * 0.98, 1);
    TEST_ASSERT_EQUAL_INT(NSM_PATH_ENVELOPE, check(&p, &le));
}

/* max over the segment p0 -> p1 of |J K_d^-1 H J^-1 u|, s, computed independently: the arm model (Table 1 with a 2 kg
 * payload; elbow down), 201 points evenly along the segment */
static double model_inertia_gain(double x0, double y0, double x1, double y1, const double kd[2])
{
    arm_params ap;
    double len = hypot(x1 - x0, y1 - y0), u[2] = {(x1 - x0) / len, (y1 - y0) / len}, best = 0;
    arm_model_table1(&ap);
    ap.payload_kg = 2.0;
    for (int i = 0; i <= 200; i++) {
        double x[2] = {x0 + (x1 - x0) * i / 200.0, y0 + (y1 - y0) * i / 200.0}, q[2], qd[2] = {0, 0}, h[2][2], c[2],
               g[2];
        TEST_ASSERT_TRUE(arm_model_ik(&ap, x, q));
        arm_model_terms(&ap, q, qd, h, c, g);
        double j11 = -ap.l1_m * sin(q[0]) - ap.l2_m * sin(q[0] + q[1]), j12 = -ap.l2_m * sin(q[0] + q[1]);
        double j21 = ap.l1_m * cos(q[0]) + ap.l2_m * cos(q[0] + q[1]), j22 = ap.l2_m * cos(q[0] + q[1]);
        double det = j11 * j22 - j12 * j21;
        double qa[2] = {(j22 * u[0] - j12 * u[1]) / det, (-j21 * u[0] + j11 * u[1]) / det};
        double sq[2] = {(h[0][0] * qa[0] + h[0][1] * qa[1]) / kd[0], (h[1][0] * qa[0] + h[1][1] * qa[1]) / kd[1]};
        best = fmax(best, hypot(j11 * sq[0] + j12 * sq[1], j21 * sq[0] + j22 * sq[1]));
    }
    return best;
}

static void test_path_straight_moves_bound_the_unlearned_inertia_error(void)
{
    /* k = 1 (no K_i condition): a one-shot move's inertia torque, tau = H J^-1 Xddot_d, is un-learned; through K_d
     * it is a Cartesian velocity disturbance d = k J K_d^-1 tau, whose error the loop bounds by G |jump of d| (the
     * line's acceleration steps: a, 2 a at a triangle's apex) or |d'| / (alpha K_i lambda) (the p2p's quintic, peak
     * jerk 10.39 a / T), G = 1 / (e sqrt(alpha K_i lambda)): below e_max = 0.5 mm */
    nsm_path_limits l;
    cfg.ctrl.geom_est = cfg.ctrl.geom_nominal;
    nsm_app_path_limits(&cfg, &l);
    double kd[2] = {tu_d(cfg.ctrl.kd[0]), tu_d(cfg.ctrl.kd[1])};
    double ab = tu_d(cfg.ctrl.alpha[0]) * tu_d(cfg.ctrl.ki[0]) * tu_d(cfg.ctrl.lambda), gs = exp(-1.0) / sqrt(ab);
    double gain = model_inertia_gain(0.55, -0.05, 0.45, 0.08, kd), dist = hypot(0.1, 0.13);
    TEST_ASSERT_TRUE(gain > 0.05 && gain < 1.0);
    for (uint32_t type = NSM_PATH_LINE; type <= NSM_PATH_P2P; type++) {
        double v = type == NSM_PATH_LINE ? 0.2 : 1.0, lo = 0.01, hi = 5.0;
        for (int it = 0; it < 40; it++) {
            double a = 0.5 * (lo + hi), e;
            if (type == NSM_PATH_LINE) {
                e = gs * (dist > v * v / a ? a : 2 * a) * gain;
            } else {
                double t = sqrt(5.773502691896258 * dist / a);
                e = fmin(gs * gain * a, gain * 10.392304845413264 * a / t / ab);
            }
            if (e < 0.0005)
                lo = a;
            else
                hi = a;
        }
        nsm_path p = segment(type, 0.55, -0.05, 0.45, 0.08, v, lo * 0.97);
        TEST_ASSERT_EQUAL_INT(NSM_PATH_OK, check(&p, &l));
        p = segment(type, 0.55, -0.05, 0.45, 0.08, v, lo * 1.03);
        TEST_ASSERT_EQUAL_INT(NSM_PATH_ENVELOPE, check(&p, &l));
        /* the smooth quintic may accelerate about 4x harder than the trapezoid's steps (0.412 / 0.095 m/s^2) */
        printf("k = 1, %s: a_max < %.3f m/s^2\n", type == NSM_PATH_LINE ? "line" : "p2p", lo);
        TEST_ASSERT_TRUE(type == NSM_PATH_LINE ? lo < 0.15 : lo > 0.3);
    }
}

static void test_app_takes_a_checked_user_path_and_refuses_a_bad_one(void)
{
    nsm_app app;
    nsm_vec2 start;
    cfg.user_path = segment(NSM_PATH_LINE, 0.45, -0.05, 0.55, 0.05, 0.1, 0.5);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_config_check(&cfg));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_init(&app, &cfg));
    TEST_ASSERT_EQUAL_INT(NSM_TRAJ_LINE, app.cfg.path.kind);
    nsm_traj_start(&app.cfg.path, &start);
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-6, 2e-5), 0.45, tu_d(start.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-6, 2e-5), -0.05, tu_d(start.v[1]));
    cfg.user_path = circle(0.75, 0.0, 0.1, 2.5, 1); /* outside the workspace */
    TEST_ASSERT_EQUAL_INT(NSM_PATH_WORKSPACE, nsm_app_path_reason(&cfg, NULL));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_app_config_check(&cfg));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_app_init(&app, &cfg));
    TEST_ASSERT_EQUAL_INT(NSM_APP_FAULT, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_CONFIG_INVALID, nsm_app_get_fault(&app));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_path_the_paper_circle_passes_with_the_tuned_gains);
    RUN_TEST(test_path_bad_arguments_are_refused);
    RUN_TEST(test_path_workspace_is_exact_for_circles_and_segments);
    RUN_TEST(test_path_joint_limits_on_either_elbow_branch);
    RUN_TEST(test_path_joint_speed_limit_on_a_circle_around_the_shoulder);
    RUN_TEST(test_path_torque_is_the_inverse_dynamics_of_the_arm_model);
    RUN_TEST(test_path_torque_limit_refuses_a_circle_too_fast_for_the_motors);
    RUN_TEST(test_path_envelope_is_the_k_i_condition);
    RUN_TEST(test_path_straight_moves_bound_the_unlearned_inertia_error);
    RUN_TEST(test_app_takes_a_checked_user_path_and_refuses_a_bad_one);
    return UNITY_END();
}
