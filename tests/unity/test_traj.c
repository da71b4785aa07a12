/* Unity tests of the desired trajectories against analytic values and finite differences. */
#include <math.h>

#include "nsm_traj.h"
#include "test_util.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static const double PI = 3.14159265358979323846;

static void sample(const nsm_traj *tr, double t_s, double x[2], double v[2], double a[2])
{
    nsm_traj_sample s;
    nsm_traj_eval(tr, (uint64_t)llround(t_s * 1e6), &s);
    for (int i = 0; i < 2; i++) {
        x[i] = nsm_acc_to_double(s.x_m.v[i]);
        v[i] = tu_d(s.xd_m_s.v[i]);
        a[i] = tu_d(s.xdd_m_s2.v[i]);
    }
}

static void test_traj_paper_circle_matches_analytic_circle(void)
{
    nsm_traj tr;
    nsm_traj_paper_circle(&tr);
    const double w = 2 * PI / 2.5;
    double worst_x = 0, worst_v = 0, worst_a = 0;
    for (int k = 0; k < 2500; k += 7) {
        double t = k * 1e-3, x[2], v[2], a[2];
        sample(&tr, t, x, v, a);
        worst_x = fmax(worst_x, fmax(fabs(x[0] - (0.5 + 0.1 * cos(w * t))), fabs(x[1] - 0.1 * sin(w * t))));
        worst_v = fmax(worst_v, fmax(fabs(v[0] + 0.1 * w * sin(w * t)), fabs(v[1] - 0.1 * w * cos(w * t))));
        worst_a = fmax(worst_a, fmax(fabs(a[0] + 0.1 * w * w * cos(w * t)), fabs(a[1] + 0.1 * w * w * sin(w * t))));
    }
    /* fixed: r = 0.1 m is 6.1e-6 m off in Q15.16 */
    TU_ASSERT_BELOW(worst_x, TU_TOL(1e-6, 8e-6));
    TU_ASSERT_BELOW(worst_v, TU_TOL(1e-6, 1e-4));
    TU_ASSERT_BELOW(worst_a, TU_TOL(1e-5, 2e-4));
}

static void test_traj_circle_velocity_and_acceleration_are_derivatives(void)
{
    nsm_traj tr;
    nsm_traj_paper_circle(&tr);
    const double h = 1e-3;
    double worst_v = 0, worst_a = 0;
    for (int k = 1; k < 40; k++) {
        double t = k * 0.061, xp[2], xm[2], v[2], vp[2], vm[2], a[2], d[2];
        sample(&tr, t + h, xp, vp, d);
        sample(&tr, t - h, xm, vm, d);
        sample(&tr, t, d, v, a);
        for (int i = 0; i < 2; i++) {
            worst_v = fmax(worst_v, fabs((xp[i] - xm[i]) / (2 * h) - v[i]));
            worst_a = fmax(worst_a, fabs((vp[i] - vm[i]) / (2 * h) - a[i]));
        }
    }
    TU_ASSERT_BELOW(worst_v, TU_TOL(1e-4, 3e-4));
    TU_ASSERT_BELOW(worst_a, TU_TOL(1e-3, 5e-2));
}

static void test_traj_circle_has_no_drift_after_many_laps(void)
{
    nsm_traj tr;
    nsm_traj_paper_circle(&tr);
    nsm_traj_sample s0, s1;
    nsm_traj_eval(&tr, 0, &s0);
    nsm_traj_eval(&tr, (uint64_t)2500000u * 100000u, &s1); /* 100000 laps, 69 hours */
    TEST_ASSERT_TRUE(s0.x_m.v[0] == s1.x_m.v[0] && s0.x_m.v[1] == s1.x_m.v[1]);
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-7, 8e-6), 0.6, nsm_acc_to_double(s0.x_m.v[0]));
}

static void test_traj_move_meets_endpoints_with_zero_velocity_and_acceleration(void)
{
    nsm_traj tr;
    nsm_vec2 p0 = {{tu_r(0.65), tu_r(0.05)}}, p1 = {{tu_r(0.6), tu_r(0.0)}};
    nsm_traj_move(&tr, &p0, &p1, 2000000u);
    double x[2], v[2], a[2];
    sample(&tr, 0.0, x, v, a);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.65, x[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.05, x[1]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.0, v[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.0, a[0]);
    sample(&tr, 2.0, x, v, a);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.6, x[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.0, x[1]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-6, 0.0, v[1]);
    sample(&tr, 5.0, x, v, a); /* holds at the end */
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.6, x[0]);
    /* midpoint: s(1/2) = 1/2, s'(1/2) = 15/8 per unit time */
    sample(&tr, 1.0, x, v, a);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.625, x[0]);
    TEST_ASSERT_DOUBLE_WITHIN(TU_TOL(1e-5, 2e-4), -0.05 * 1.875 / 2.0, v[0]);
}

static void test_traj_move_velocity_is_derivative_of_position(void)
{
    nsm_traj tr;
    nsm_vec2 p0 = {{tu_r(0.3), tu_r(-0.2)}}, p1 = {{tu_r(0.6), tu_r(0.1)}};
    nsm_traj_move(&tr, &p0, &p1, 1500000u);
    const double h = 1e-3;
    double worst = 0;
    for (int k = 1; k < 30; k++) {
        double t = k * 0.05, xp[2], xm[2], v[2], d[2];
        sample(&tr, t + h, xp, d, d);
        sample(&tr, t - h, xm, d, d);
        sample(&tr, t, d, v, d);
        for (int i = 0; i < 2; i++) worst = fmax(worst, fabs((xp[i] - xm[i]) / (2 * h) - v[i]));
    }
    /* fixed: the quintic is evaluated in Q15.16 (u resolution 1.5e-5) */
    TU_ASSERT_BELOW(worst, TU_TOL(3e-4, 2e-2));
}

static void test_traj_hold_is_constant(void)
{
    nsm_traj tr;
    nsm_vec2 p = {{tu_r(0.55), tu_r(-0.1)}}, st;
    nsm_traj_hold(&tr, &p);
    double x[2], v[2], a[2];
    sample(&tr, 123.0, x, v, a);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.55, x[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, -0.1, x[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, v[0]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, a[1]);
    nsm_traj_start(&tr, &st);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.55, tu_d(st.v[0]));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_traj_paper_circle_matches_analytic_circle);
    RUN_TEST(test_traj_circle_velocity_and_acceleration_are_derivatives);
    RUN_TEST(test_traj_circle_has_no_drift_after_many_laps);
    RUN_TEST(test_traj_move_meets_endpoints_with_zero_velocity_and_acceleration);
    RUN_TEST(test_traj_move_velocity_is_derivative_of_position);
    RUN_TEST(test_traj_hold_is_constant);
    return UNITY_END();
}
