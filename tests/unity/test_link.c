/* Unity tests of the drive link (nsm_link): frames pushed into the fake HAL,
 * nsm_link_drain, then the drive records and the rx_* counters. Exact
 * thresholds of the plausibility checks (jump, speed change, speed limit,
 * replay, out of order) and which frame is the first one to trip them. */
#include <string.h>

#include "fake_hal.h"
#include "nsm_link.h"
#include "nsm_proto.h"
#include "test_util.h"
#include "unity.h"

static nsm_link link;
static nsm_app_counters cnt;

/* The defaults of nsm_app_config, as nsm_app_init derives them (tick 1 ms). */
static void default_limits(nsm_link_limits *lim)
{
    memset(lim, 0, sizeof *lim);
    lim->tick_s = tu_r(0.001);
    lim->feedback_timeout_ticks = 3u;
    lim->late_steps_max = nsm_from_int(4);
    lim->max_jump_rad = tu_r(0.002);
    lim->max_dqd_rad_s = tu_r(1.0);
    lim->qd_max_rad_s = tu_r(10.0);
    lim->q_min_rad[0] = tu_r(-3.1);
    lim->q_max_rad[0] = tu_r(3.1);
    lim->q_min_rad[1] = tu_r(-3.0);
    lim->q_max_rad[1] = tu_r(3.0);
}

void setUp(void)
{
    nsm_link_limits lim;
    fake_hal_reset();
    default_limits(&lim);
    nsm_link_init(&link, &lim);
    memset(&cnt, 0, sizeof cnt);
}

void tearDown(void) {}

static void push(const nsm_can_frame *f) { TEST_ASSERT_EQUAL_INT(0, fake_hal_push_rx(f)); }

static void push_enc(uint8_t ax, double q_rad, double qd_rad_s)
{
    nsm_can_frame f;
    nsm_proto_encoder e;
    e.pos_rad = nsm_acc_from_double(q_rad);
    e.vel_rad_s = tu_r(qd_rad_s);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_encoder(ax, &e, &f));
    push(&f);
}

static void push_hb(uint8_t ax, uint32_t err, uint8_t state)
{
    nsm_can_frame f;
    nsm_proto_heartbeat hb = {err, state, 0, 0};
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_heartbeat(ax, &hb, &f));
    push(&f);
}

/* One tick of the link: ages, then every queued frame. */
static void tick(void)
{
    nsm_link_tick_begin(&link);
    nsm_link_drain(&link, &cnt);
}

/* Tick with one encoder sample of drive 1 (q, qd); returns 1 if it was used (age 0). */
static int tick_enc(double q_rad, double qd_rad_s)
{
    push_enc(1, q_rad, qd_rad_s);
    tick();
    return link.drive[0].enc_age_ticks == 0u;
}

static double q_used(void) { return nsm_acc_to_double(link.drive[0].enc.pos_rad); }

/* ---------------------------------------------------------------- ages, heartbeats, frame sorting */

static void test_link_init_has_received_nothing(void)
{
    for (unsigned i = 0; i < 2; i++) {
        TEST_ASSERT_EQUAL_UINT32(NSM_LINK_AGE_MAX, link.drive[i].hb_age_ticks);
        TEST_ASSERT_EQUAL_UINT32(NSM_LINK_AGE_MAX, link.drive[i].enc_age_ticks);
        TEST_ASSERT_EQUAL_UINT8(0, link.drive[i].hb_seen);
        TEST_ASSERT_EQUAL_UINT8(0, link.drive[i].enc_seen);
    }
    tick();
    TEST_ASSERT_EQUAL_UINT32(NSM_LINK_AGE_MAX, link.drive[0].enc_age_ticks); /* saturates */
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_frames);
}

static void test_link_ages_count_ticks_and_flags_last_one_tick(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.5, 0.0));
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_fresh);
    tick();
    tick();
    TEST_ASSERT_EQUAL_UINT32(2, link.drive[0].enc_age_ticks);
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_fresh); /* only a controller step uses it up */
    link.drive[0].enc_bad = link.drive[0].enc_overspeed = link.drive[0].enc_beyond_limit = 1u;
    link.drive[1].hb_age_ticks = NSM_LINK_AGE_MAX - 1u;
    tick();
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_overspeed);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_beyond_limit);
    TEST_ASSERT_EQUAL_UINT32(NSM_LINK_AGE_MAX, link.drive[1].hb_age_ticks);
    tick();
    TEST_ASSERT_EQUAL_UINT32(NSM_LINK_AGE_MAX, link.drive[1].hb_age_ticks);
}

static void test_link_stores_a_heartbeat_of_the_right_drive(void)
{
    push_hb(2, 0x40u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL);
    tick();
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].hb_seen);
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[1].hb_seen);
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[1].hb_new);
    TEST_ASSERT_EQUAL_UINT32(0, link.drive[1].hb_age_ticks);
    TEST_ASSERT_EQUAL_UINT32(0x40u, link.drive[1].hb.axis_error);
    TEST_ASSERT_EQUAL_UINT8(NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, link.drive[1].hb.axis_state);
    link.drive[1].hb_new = 0u;
    tick();
    TEST_ASSERT_EQUAL_UINT32(1, link.drive[1].hb_age_ticks);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[1].hb_new);
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_frames);
}

/* (was test_app_ignores_and_counts_malformed_frames, through the whole tick) */
static void test_link_counts_malformed_unknown_and_ignored_frames(void)
{
    nsm_can_frame f;
    nsm_proto_heartbeat hb = {0x40, NSM_AXIS_STATE_IDLE, 0, 0};
    nsm_proto_encoder e = {nsm_acc_from_double(2.0), 0};
    nsm_proto_status st;
    memset(&st, 0, sizeof st);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_heartbeat(1, &hb, &f));
    f.dlc = 7; /* wrong DLC */
    push(&f);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_encoder(2, &e, &f));
    f.dlc = 4;
    push(&f);
    f.id = 0x123u; /* not in the DBC */
    push(&f);
    f.id = 0x61u; /* a heartbeat id of node 3 */
    f.dlc = 8;
    push(&f);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_torque(1, tu_r(5.0), &f)); /* a command, not for us */
    push(&f);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_status(&st, &f)); /* a board frame (another board) */
    push(&f);
    tick();
    TEST_ASSERT_EQUAL_UINT32(6, cnt.rx_frames);
    TEST_ASSERT_EQUAL_UINT32(2, cnt.rx_malformed);
    TEST_ASSERT_EQUAL_UINT32(2, cnt.rx_unknown);
    TEST_ASSERT_EQUAL_UINT32(2, cnt.rx_ignored);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].hb_seen);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[1].enc_seen);
}

/* (was test_app_drains_at_most_32_frames_per_tick) */
static void test_link_drains_at_most_32_frames_per_tick(void)
{
    nsm_can_frame f;
    memset(&f, 0, sizeof f);
    f.id = 0x123u;
    for (unsigned i = 0; i < 40; i++) push(&f);
    tick();
    TEST_ASSERT_EQUAL_UINT32(NSM_LINK_RX_MAX_PER_TICK, cnt.rx_frames);
    TEST_ASSERT_EQUAL_UINT(40 - NSM_LINK_RX_MAX_PER_TICK, fake_hal_rx_pending());
    tick();
    TEST_ASSERT_EQUAL_UINT32(40, cnt.rx_frames);
}

/* ---------------------------------------------------------------- plausibility thresholds */

static void test_link_a_position_jump_trips_above_max_jump_not_below(void)
{
    /* moving at 0.5 rad/s: 0.5 mrad per tick expected; 1.8 mrad more is plausible, 2.2 is not */
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    TEST_ASSERT_TRUE(tick_enc(0.1 + 0.0005 + 0.0018, 0.5));
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_implausible);
    double q = q_used();
    TEST_ASSERT_FALSE(tick_enc(q + 0.0005 + 0.0022, 0.5));
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_bad);
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_implausible);
    TEST_ASSERT_EQUAL_DOUBLE(q, q_used()); /* not stored */
    /* the first one that trips: just over max_jump_rad (margin: the build's angle resolution) */
    setUp();
    const double m = TU_TOL(1e-5, 5e-5);
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.0));
    TEST_ASSERT_TRUE(tick_enc(0.1 + 0.002 - m, 0.0));
    TEST_ASSERT_FALSE(tick_enc(q_used() + 0.002 + m, 0.0));
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_implausible);
}

static void test_link_a_jump_is_not_checked_across_a_gap(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    tick(); /* a lost frame: the next sample is two ticks newer, the time between them unknown */
    TEST_ASSERT_TRUE(tick_enc(0.1 + 0.01, 0.5));
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_implausible);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
}

static void test_link_a_speed_change_trips_above_max_dqd_not_below(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    TEST_ASSERT_TRUE(tick_enc(0.1 + 0.0005, 1.4)); /* +0.9 rad/s in one tick */
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_implausible);
    double q = q_used();
    TEST_ASSERT_FALSE(tick_enc(q + 0.0014, 2.5)); /* +1.1 rad/s */
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_bad);
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_implausible);
}

static void test_link_a_speed_above_the_limit_is_overspeed_not_implausible(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.1, 9.9));
    TEST_ASSERT_FALSE(tick_enc(0.1 + 0.0099, 10.1)); /* plausible against 9.9, but too fast */
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_overspeed);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_implausible);
    setUp();
    TEST_ASSERT_FALSE(tick_enc(0.1, -10.1)); /* the very first sample too */
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_overspeed);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_seen);
}

static void test_link_a_repeated_frame_is_a_replay_only_while_moving(void)
{
    /* 0.2 rad/s = 0.2 mrad per tick > 50 urad: a bit-identical repeat is no new measurement */
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.2));
    TEST_ASSERT_FALSE(tick_enc(0.1, 0.2));
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_replayed);
    TEST_ASSERT_EQUAL_UINT32(1, link.drive[0].enc_replays);
    TEST_ASSERT_EQUAL_UINT32(1, link.drive[0].enc_age_ticks);
    TEST_ASSERT_TRUE(tick_enc(0.1 + 0.0004, 0.2)); /* the next new one resets the replay count */
    TEST_ASSERT_EQUAL_UINT32(0, link.drive[0].enc_replays);
    setUp();
    /* 0.02 rad/s = 20 urad per tick: a coarse sender may repeat a frame */
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.02));
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.02));
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_replayed);
}

static void test_link_a_late_sample_behind_the_one_in_use_is_not_used(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    TEST_ASSERT_TRUE(tick_enc(0.1005, 0.5));
    double q = q_used();
    push_enc(1, 0.1, 0.5); /* the older frame again, delayed: one step behind */
    tick();
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_out_of_order);
    TEST_ASSERT_EQUAL_UINT32(1, link.drive[0].enc_replays);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
    TEST_ASSERT_EQUAL_DOUBLE(q, q_used());
    push_enc(1, 0.1, 0.5); /* the same late frame once more: still only stale */
    tick();
    TEST_ASSERT_EQUAL_UINT32(2, cnt.rx_out_of_order);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
    TEST_ASSERT_TRUE(tick_enc(0.1005 + 0.0015, 0.5)); /* three steps on: new again */
    TEST_ASSERT_EQUAL_UINT32(0, link.drive[0].enc_replays);
}

static void test_link_a_sample_ahead_by_less_than_half_a_step_is_new(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    /* behind by 0.2 mrad (< half of the 0.5 mrad step): not out of order, only a small jump */
    TEST_ASSERT_TRUE(tick_enc(0.1 - 0.0002, 0.5));
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_out_of_order);
}

static void test_link_a_second_different_sample_behind_is_a_bad_measurement(void)
{
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    TEST_ASSERT_TRUE(tick_enc(0.1005, 0.5));
    push_enc(1, 0.1, 0.5);
    tick();
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_out_of_order);
    push_enc(1, 0.0998, 0.5); /* another, different one behind: the stream contradicts 0.1005 */
    tick();
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_bad);
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_implausible);
}

static void test_link_a_sample_far_behind_is_a_bad_measurement(void)
{
    /* late_steps_max (4) steps of 0.5 mrad + max_jump (2 mrad) = 4 mrad is the most a late one lags */
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    push_enc(1, 0.1 - 0.0038, 0.5);
    tick();
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_out_of_order);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
    setUp();
    TEST_ASSERT_TRUE(tick_enc(0.1, 0.5));
    push_enc(1, 0.1 - 0.0042, 0.5);
    tick();
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_out_of_order);
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_bad);
}

static void test_link_a_late_sample_beyond_the_joint_limit_is_flagged(void)
{
    /* moving up from below q_min of joint 1 (-3.1 rad): the late sample is the older, beyond it */
    TEST_ASSERT_TRUE(tick_enc(-3.1002, 0.5));
    TEST_ASSERT_TRUE(tick_enc(-3.0997, 0.5));
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_beyond_limit); /* new samples: the supervisor checks them */
    push_enc(1, -3.1002, 0.5);
    tick();
    TEST_ASSERT_EQUAL_UINT32(1, cnt.rx_out_of_order);
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[0].enc_beyond_limit);
}

static void test_link_checks_compare_each_drive_with_its_own_samples(void)
{
    push_enc(1, 0.1, 0.5);
    push_enc(2, 1.2, -0.5);
    tick();
    push_enc(2, 1.2 - 0.0005, -0.5);
    push_enc(1, 0.1 + 0.0005, 0.5);
    tick();
    TEST_ASSERT_EQUAL_UINT32(0, link.drive[0].enc_age_ticks);
    TEST_ASSERT_EQUAL_UINT32(0, link.drive[1].enc_age_ticks);
    TEST_ASSERT_EQUAL_UINT32(0, cnt.rx_implausible);
    push_enc(2, 0.1 + 0.001, 0.5); /* drive 1's stream under drive 2's id: a mixed-up drive */
    tick();
    TEST_ASSERT_EQUAL_UINT8(1, link.drive[1].enc_bad);
    TEST_ASSERT_EQUAL_UINT8(0, link.drive[0].enc_bad);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_link_init_has_received_nothing);
    RUN_TEST(test_link_ages_count_ticks_and_flags_last_one_tick);
    RUN_TEST(test_link_stores_a_heartbeat_of_the_right_drive);
    RUN_TEST(test_link_counts_malformed_unknown_and_ignored_frames);
    RUN_TEST(test_link_drains_at_most_32_frames_per_tick);
    RUN_TEST(test_link_a_position_jump_trips_above_max_jump_not_below);
    RUN_TEST(test_link_a_jump_is_not_checked_across_a_gap);
    RUN_TEST(test_link_a_speed_change_trips_above_max_dqd_not_below);
    RUN_TEST(test_link_a_speed_above_the_limit_is_overspeed_not_implausible);
    RUN_TEST(test_link_a_repeated_frame_is_a_replay_only_while_moving);
    RUN_TEST(test_link_a_late_sample_behind_the_one_in_use_is_not_used);
    RUN_TEST(test_link_a_sample_ahead_by_less_than_half_a_step_is_new);
    RUN_TEST(test_link_a_second_different_sample_behind_is_a_bad_measurement);
    RUN_TEST(test_link_a_sample_far_behind_is_a_bad_measurement);
    RUN_TEST(test_link_a_late_sample_beyond_the_joint_limit_is_flagged);
    RUN_TEST(test_link_checks_compare_each_drive_with_its_own_samples);
    return UNITY_END();
}
