/* Unity tests of the supervision checks (nsm_super) on hand-made drive records
 * and controller outputs: the order of the drive checks, which checks apply
 * only in the controlled states, and the exact boundaries of the timeouts,
 * joint limits, torque limits, workspace and the two timers. */
#include <math.h>
#include <string.h>

#include "nsm_super.h"
#include "test_util.h"
#include "unity.h"

static nsm_app_config cfg;
static nsm_super sup;
static nsm_link_drive d;

/* A healthy drive in closed loop at q = 0.3 rad with a sample of this tick. */
static void healthy(nsm_link_drive *x)
{
    memset(x, 0, sizeof *x);
    x->hb.axis_state = NSM_AXIS_STATE_CLOSED_LOOP_CONTROL;
    x->hb_seen = x->hb_new = 1u;
    x->enc.pos_rad = nsm_acc_from_double(0.3);
    x->enc_seen = 1u;
}

void setUp(void)
{
    nsm_app_default_config(&cfg);
    nsm_super_init(&sup, &cfg);
    healthy(&d);
}

void tearDown(void) {}

static nsm_fault ctl(const nsm_link_drive *x) { return nsm_super_drive_fault(&cfg, x, 0u, 1); }
static nsm_fault enabling(const nsm_link_drive *x) { return nsm_super_drive_fault(&cfg, x, 0u, 0); }

static void test_super_a_healthy_drive_has_no_fault(void)
{
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, ctl(&d));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, enabling(&d));
    TEST_ASSERT_TRUE(nsm_super_drive_ready(&cfg, &d));
}

static void test_super_drive_ready_boundaries(void)
{
    d.hb_age_ticks = cfg.heartbeat_timeout_ticks;
    d.enc_age_ticks = cfg.feedback_timeout_ticks;
    TEST_ASSERT_TRUE(nsm_super_drive_ready(&cfg, &d));
    d.hb_age_ticks++;
    TEST_ASSERT_FALSE(nsm_super_drive_ready(&cfg, &d));
    healthy(&d);
    d.enc_age_ticks = cfg.feedback_timeout_ticks + 1u;
    TEST_ASSERT_FALSE(nsm_super_drive_ready(&cfg, &d));
    healthy(&d);
    d.hb_new = 0u; /* the heartbeat predates the last command */
    TEST_ASSERT_FALSE(nsm_super_drive_ready(&cfg, &d));
    healthy(&d);
    d.hb.axis_error = 1u;
    TEST_ASSERT_FALSE(nsm_super_drive_ready(&cfg, &d));
    healthy(&d);
    d.enc_seen = 0u;
    TEST_ASSERT_FALSE(nsm_super_drive_ready(&cfg, &d));
    healthy(&d);
    d.hb.axis_state = NSM_AXIS_STATE_IDLE; /* ready to be enabled from IDLE */
    TEST_ASSERT_TRUE(nsm_super_drive_ready(&cfg, &d));
}

static void test_super_heartbeat_timeout_trips_one_tick_after_the_limit(void)
{
    d.hb_age_ticks = cfg.heartbeat_timeout_ticks;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, ctl(&d));
    d.hb_age_ticks++;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_HEARTBEAT_TIMEOUT, ctl(&d));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_HEARTBEAT_TIMEOUT, enabling(&d));
}

static void test_super_drive_checks_come_in_their_order(void)
{
    /* everything wrong at once: each fix uncovers the next check */
    d.hb_age_ticks = cfg.heartbeat_timeout_ticks + 1u;
    d.hb.axis_error = 1u;
    d.hb.axis_state = NSM_AXIS_STATE_IDLE;
    d.enc_bad = d.enc_overspeed = d.enc_beyond_limit = 1u;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_HEARTBEAT_TIMEOUT, ctl(&d));
    d.hb_age_ticks = 0u;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_DRIVE_ERROR, ctl(&d));
    d.hb.axis_error = 0u;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_DRIVE_LEFT_CLOSED_LOOP, ctl(&d));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_BAD_MEASUREMENT, enabling(&d)); /* not closed loop yet: fine */
    d.hb.axis_state = NSM_AXIS_STATE_CLOSED_LOOP_CONTROL;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_BAD_MEASUREMENT, ctl(&d));
    d.enc_bad = 0u;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_OVERSPEED, ctl(&d));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_OVERSPEED, enabling(&d));
    d.enc_overspeed = 0u;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_JOINT_LIMIT, ctl(&d));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, enabling(&d)); /* the rest only while controlled */
}

static void test_super_feedback_timeout_or_stale_one_tick_after_the_limit(void)
{
    d.enc_age_ticks = cfg.feedback_timeout_ticks;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, ctl(&d));
    d.enc_age_ticks++;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_FEEDBACK_TIMEOUT, ctl(&d));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, enabling(&d));
    d.enc_replays = 1u; /* frames came, but none was new */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_FEEDBACK_STALE, ctl(&d));
}

static void test_super_joint_limits_are_inclusive_and_checked_on_new_samples(void)
{
    d.enc.pos_rad = nsm_acc_from_real(cfg.q_max_rad[0]);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, ctl(&d));
    d.enc.pos_rad = nsm_acc_from_real(cfg.q_min_rad[0]);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, ctl(&d));
    d.enc.pos_rad = nsm_acc_from_double(tu_d(cfg.q_min_rad[0]) - 1e-4);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_JOINT_LIMIT, ctl(&d));
    d.enc_age_ticks = 1u; /* the same sample a tick later: checked when it was new */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, ctl(&d));
    /* joint 2 has its own limits (+-3.0 rad): 3.05 rad is beyond them, not beyond joint 1's */
    d.enc_age_ticks = 0u;
    d.enc.pos_rad = nsm_acc_from_double(3.05);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_drive_fault(&cfg, &d, 0u, 1));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_JOINT_LIMIT, nsm_super_drive_fault(&cfg, &d, 1u, 1));
}

static void test_super_drives_fault_reports_the_first_drive(void)
{
    nsm_link_drive two[2];
    unsigned idx = 7u;
    healthy(&two[0]);
    healthy(&two[1]);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_drives_fault(&cfg, two, 1, &idx));
    TEST_ASSERT_EQUAL_UINT(7u, idx);
    two[1].hb.axis_error = 4u;
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_DRIVE_ERROR, nsm_super_drives_fault(&cfg, two, 1, &idx));
    TEST_ASSERT_EQUAL_UINT(1u, idx);
    two[0].enc_bad = 1u; /* drive 1 is checked first, whatever its fault */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_BAD_MEASUREMENT, nsm_super_drives_fault(&cfg, two, 1, &idx));
    TEST_ASSERT_EQUAL_UINT(0u, idx);
}

static void test_super_torque_limits_are_inclusive(void)
{
    nsm_vec2 tau = {{cfg.ctrl.tau_max_Nm[0], nsm_neg(cfg.ctrl.tau_max_Nm[1])}};
    TEST_ASSERT_TRUE(nsm_super_torque_ok(&cfg, &tau));
    tau.v[1] = tu_r(-20.01);
    TEST_ASSERT_FALSE(nsm_super_torque_ok(&cfg, &tau));
    tau.v[1] = 0;
    tau.v[0] = tu_r(50.01);
    TEST_ASSERT_FALSE(nsm_super_torque_ok(&cfg, &tau));
#if !TU_FIXED
    tau.v[0] = (nsm_real)NAN;
    TEST_ASSERT_FALSE(nsm_super_torque_ok(&cfg, &tau));
    tau.v[0] = (nsm_real)INFINITY;
    TEST_ASSERT_FALSE(nsm_super_torque_ok(&cfg, &tau));
#endif
}

static nsm_ctrl_out out_at(double x, double y, double dx, double dy)
{
    nsm_ctrl_out o;
    memset(&o, 0, sizeof o);
    o.x_m.v[0] = tu_r(x);
    o.x_m.v[1] = tu_r(y);
    o.dx_m.v[0] = tu_r(dx);
    o.dx_m.v[1] = tu_r(dy);
    return o;
}

static void test_super_workspace_annulus(void)
{
    nsm_ctrl_out o = out_at(0.0, 0.5, 0, 0);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &o));
    o = out_at(0.0, 0.81, 0, 0);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &o));
    o = out_at(0.6, 0.6, 0, 0); /* |X| = 0.849 m > 0.82 */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_WORKSPACE_LIMIT, nsm_super_output_fault(&sup, &cfg, &o));
    o = out_at(-0.14, 0.14, 0, 0); /* |X| = 0.198 m < 0.2 */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_WORKSPACE_LIMIT, nsm_super_output_fault(&sup, &cfg, &o));
    o = out_at(-0.15, 0.14, 0, 0); /* 0.205 m */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &o));
}

static void test_super_tracking_error_trips_after_track_err_ticks_steps_in_a_row(void)
{
    nsm_ctrl_out far = out_at(0.0, 0.5, 0.12, 0.1); /* |dX| = 0.156 m > 0.15 */
    nsm_ctrl_out near = out_at(0.0, 0.5, 0.1, 0.1); /* 0.141 m */
    for (uint32_t i = 0; i < cfg.track_err_ticks; i++)
        TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &far));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &near)); /* resets the count */
    for (uint32_t i = 0; i < cfg.track_err_ticks; i++)
        TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &far));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_TRACKING_ERROR, nsm_super_output_fault(&sup, &cfg, &far)); /* the 201st */
    nsm_super_track_restart(&sup);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &far));
    cfg.track_err_max_m = 0; /* off */
    nsm_super_init(&sup, &cfg);
    for (uint32_t i = 0; i < 3u * cfg.track_err_ticks; i++)
        TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_super_output_fault(&sup, &cfg, &far));
}

static void test_super_error_passive_trips_after_error_passive_ticks_in_a_row(void)
{
    for (uint32_t i = 0; i < cfg.error_passive_ticks; i++)
        TEST_ASSERT_FALSE(nsm_super_error_passive_expired(&sup, &cfg, 1));
    TEST_ASSERT_FALSE(nsm_super_error_passive_expired(&sup, &cfg, 0)); /* one good tick resets it */
    for (uint32_t i = 0; i < cfg.error_passive_ticks; i++)
        TEST_ASSERT_FALSE(nsm_super_error_passive_expired(&sup, &cfg, 1));
    TEST_ASSERT_TRUE(nsm_super_error_passive_expired(&sup, &cfg, 1));
    sup.error_passive_age = UINT32_MAX; /* saturates */
    TEST_ASSERT_TRUE(nsm_super_error_passive_expired(&sup, &cfg, 1));
    TEST_ASSERT_EQUAL_UINT32(UINT32_MAX, sup.error_passive_age);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_super_a_healthy_drive_has_no_fault);
    RUN_TEST(test_super_drive_ready_boundaries);
    RUN_TEST(test_super_heartbeat_timeout_trips_one_tick_after_the_limit);
    RUN_TEST(test_super_drive_checks_come_in_their_order);
    RUN_TEST(test_super_feedback_timeout_or_stale_one_tick_after_the_limit);
    RUN_TEST(test_super_joint_limits_are_inclusive_and_checked_on_new_samples);
    RUN_TEST(test_super_drives_fault_reports_the_first_drive);
    RUN_TEST(test_super_torque_limits_are_inclusive);
    RUN_TEST(test_super_workspace_annulus);
    RUN_TEST(test_super_tracking_error_trips_after_track_err_ticks_steps_in_a_row);
    RUN_TEST(test_super_error_passive_trips_after_error_passive_ticks_in_a_row);
    return UNITY_END();
}
