/* Unity tests of the board's transmit side (nsm_tx): the per-tick budget, the
 * HAL refusing frames, the command frames and the order and limits of the
 * pending-command flush, against the fake HAL's transmit log. */
#include <string.h>

#include "fake_hal.h"
#include "nsm_proto.h"
#include "nsm_tx.h"
#include "test_util.h"
#include "unity.h"

static nsm_tx tx;
static nsm_app_counters cnt;

void setUp(void)
{
    fake_hal_reset();
    memset(&tx, 0, sizeof tx);
    memset(&cnt, 0, sizeof cnt);
}

void tearDown(void) {}

static nsm_can_frame any_frame(void)
{
    nsm_can_frame f;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_estop(1u, &f));
    return f;
}

/* The id of the i-th frame sent must be the one of command bit `bit`. */
static void assert_sent(size_t i, uint32_t bit)
{
    nsm_can_frame want;
    const nsm_can_frame *got = fake_hal_tx(i);
    TEST_ASSERT_NOT_NULL(got);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(bit, &want));
    TEST_ASSERT_EQUAL_HEX32(want.id, got->id);
    TEST_ASSERT_EQUAL_UINT8(want.dlc, got->dlc);
    TEST_ASSERT_EQUAL_MEMORY(want.data, got->data, want.dlc);
}

static void test_tx_the_budget_is_exact(void)
{
    nsm_can_frame f = any_frame();
    nsm_tx_begin_tick(&tx, 3u);
    for (unsigned i = 0; i < 3; i++) TEST_ASSERT_EQUAL_INT(0, nsm_tx_send(&tx, &cnt, &f));
    TEST_ASSERT_EQUAL_INT(-1, nsm_tx_send(&tx, &cnt, &f)); /* the 4th is the first over it */
    TEST_ASSERT_EQUAL_UINT32(3, cnt.tx_frames);
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_deferred);
    TEST_ASSERT_EQUAL_UINT32(0, cnt.tx_failed);
    TEST_ASSERT_EQUAL_UINT(3, fake_hal_tx_count());
    nsm_tx_begin_tick(&tx, 3u); /* a new tick, a new budget */
    TEST_ASSERT_EQUAL_INT(0, nsm_tx_send(&tx, &cnt, &f));
}

static void test_tx_a_refused_frame_still_uses_the_budget(void)
{
    nsm_can_frame f = any_frame();
    nsm_tx_begin_tick(&tx, 2u);
    fake_hal_set_tx_room(0);
    TEST_ASSERT_EQUAL_INT(-1, nsm_tx_send(&tx, &cnt, &f));
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_failed);
    fake_hal_set_tx_room(-1);
    TEST_ASSERT_EQUAL_INT(0, nsm_tx_send(&tx, &cnt, &f));
    TEST_ASSERT_EQUAL_INT(-1, nsm_tx_send(&tx, &cnt, &f));
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_deferred);
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_frames);
}

static void test_tx_command_frames_match_their_bits(void)
{
    nsm_can_frame f;
    uint8_t ax;
    uint32_t v, w;
    uint8_t identify;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(NSM_TX_IDLE2, &f));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_set_axis_state(&f, &ax, &v));
    TEST_ASSERT_EQUAL_UINT8(2, ax);
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, v);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(NSM_TX_CLOSED1, &f));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_set_axis_state(&f, &ax, &v));
    TEST_ASSERT_EQUAL_UINT8(1, ax);
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, v);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(NSM_TX_MODE2, &f));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_controller_mode(&f, &ax, &v, &w));
    TEST_ASSERT_EQUAL_UINT8(2, ax);
    TEST_ASSERT_EQUAL_UINT32(NSM_CONTROL_MODE_TORQUE, v);
    TEST_ASSERT_EQUAL_UINT32(NSM_INPUT_MODE_PASSTHROUGH, w);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(NSM_TX_ESTOP1, &f));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_estop(&f, &ax));
    TEST_ASSERT_EQUAL_UINT8(1, ax);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(NSM_TX_CLEAR2, &f));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_clear_errors(&f, &ax, &identify));
    TEST_ASSERT_EQUAL_UINT8(2, ax);
    TEST_ASSERT_EQUAL_UINT8(0, identify);
    for (unsigned b = 0; b < NSM_TX_CMD_COUNT; b++) TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_tx_command_frame(1u << b, &f));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_tx_command_frame(0u, &f));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_tx_command_frame(1u << NSM_TX_CMD_COUNT, &f));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_tx_command_frame(NSM_TX_IDLE1 | NSM_TX_IDLE2, &f));
}

static void test_tx_flush_sends_two_per_call_in_bit_order(void)
{
    tx.pending = NSM_TX_CLOSED1 | NSM_TX_MODE1 | NSM_TX_IDLE2;
    nsm_tx_begin_tick(&tx, 3u);
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_IDLE2 | NSM_TX_MODE1, nsm_tx_flush(&tx, &cnt, tx.pending));
    TEST_ASSERT_EQUAL_UINT(2, fake_hal_tx_count());
    assert_sent(0, NSM_TX_IDLE2);
    assert_sent(1, NSM_TX_MODE1); /* mode before closed loop */
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_CLOSED1, tx.pending);
    nsm_tx_begin_tick(&tx, 3u);
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_CLOSED1, nsm_tx_flush(&tx, &cnt, tx.pending));
    TEST_ASSERT_EQUAL_HEX32(0, tx.pending);
    assert_sent(2, NSM_TX_CLOSED1);
}

static void test_tx_flush_sends_only_commands_carried_from_an_earlier_tick(void)
{
    tx.pending = NSM_TX_IDLE2;
    uint32_t carried = tx.pending;
    tx.pending |= NSM_TX_IDLE1; /* queued in this tick */
    nsm_tx_begin_tick(&tx, 3u);
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_IDLE2, nsm_tx_flush(&tx, &cnt, carried));
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_IDLE1, tx.pending);
    TEST_ASSERT_EQUAL_UINT(1, fake_hal_tx_count());
}

static void test_tx_flush_stops_at_the_first_frame_not_sent(void)
{
    tx.pending = NSM_TX_MODE1 | NSM_TX_CLOSED1;
    nsm_tx_begin_tick(&tx, 3u);
    fake_hal_set_tx_room(0);
    TEST_ASSERT_EQUAL_HEX32(0, nsm_tx_flush(&tx, &cnt, tx.pending));
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_MODE1 | NSM_TX_CLOSED1, tx.pending); /* closed loop not before mode */
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_failed);
    fake_hal_set_tx_room(-1);
    nsm_tx_begin_tick(&tx, 1u); /* room for one: the budget also stops it */
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_MODE1, nsm_tx_flush(&tx, &cnt, tx.pending));
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_deferred);
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_CLOSED1, tx.pending);
}

static void test_tx_flush_looks_only_at_the_command_bits(void)
{
    tx.pending = (1u << 20) | NSM_TX_CLEAR1;
    nsm_tx_begin_tick(&tx, 3u);
    TEST_ASSERT_EQUAL_HEX32(NSM_TX_CLEAR1, nsm_tx_flush(&tx, &cnt, tx.pending));
    TEST_ASSERT_EQUAL_HEX32(1u << 20, tx.pending); /* beyond NSM_TX_CMD_COUNT: never looked at */
    tx.pending = 0u;
    nsm_tx_begin_tick(&tx, 3u);
    TEST_ASSERT_EQUAL_HEX32(0, nsm_tx_flush(&tx, &cnt, 0xFFFFFFFFu));
    TEST_ASSERT_EQUAL_UINT(1, fake_hal_tx_count());
}

static void test_tx_send_torque_sends_both_axes_in_order(void)
{
    nsm_vec2 tau = {{tu_r(1.5), tu_r(-2.25)}};
    uint8_t ax;
    nsm_real t;
    nsm_tx_begin_tick(&tx, 3u);
    nsm_tx_send_torque(&tx, &cnt, &tau);
    TEST_ASSERT_EQUAL_UINT(2, fake_hal_tx_count());
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_torque(fake_hal_tx(0), &ax, &t));
    TEST_ASSERT_EQUAL_UINT8(1, ax);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 1.5, tu_d(t));
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_torque(fake_hal_tx(1), &ax, &t));
    TEST_ASSERT_EQUAL_UINT8(2, ax);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, -2.25, tu_d(t));
    nsm_tx_begin_tick(&tx, 1u);
    nsm_tx_send_torque(&tx, &cnt, &tau); /* axis 2 over the budget */
    TEST_ASSERT_EQUAL_UINT32(1, cnt.tx_deferred);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_tx_the_budget_is_exact);
    RUN_TEST(test_tx_a_refused_frame_still_uses_the_budget);
    RUN_TEST(test_tx_command_frames_match_their_bits);
    RUN_TEST(test_tx_flush_sends_two_per_call_in_bit_order);
    RUN_TEST(test_tx_flush_sends_only_commands_carried_from_an_earlier_tick);
    RUN_TEST(test_tx_flush_stops_at_the_first_frame_not_sent);
    RUN_TEST(test_tx_flush_looks_only_at_the_command_bits);
    RUN_TEST(test_tx_send_torque_sends_both_axes_in_order);
    return UNITY_END();
}
