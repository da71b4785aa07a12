/* Unity tests of the board protocol (firmware/core/nsm_board.c) through nsm_app_tick and the fake HAL,
 * both variants: request bytes as in the DBC (golden vectors), replies, results, state rules. */
#include <math.h>
#include <string.h>

#include "../vectors/can_golden.h"
#include "fake_hal.h"
#include "nsm_app.h"
#include "nsm_board.h"
#include "nsm_param_table.h"
#include "test_util.h"
#include "unity.h"

static nsm_app app;
static nsm_app_config cfg;
static uint8_t seq;

void setUp(void)
{
    fake_hal_reset();
    nsm_app_default_config(&cfg);
    cfg.autostart = 0;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_init(&app, &cfg));
    nsm_app_tick(&app); /* BOOT -> WAIT_DRIVES */
    fake_hal_tx_clear();
}

void tearDown(void) {}

/* Send one request, run ticks until its reply went out (at most 5: in FAULT the safe-state frames
 * take the TX budget first), return it (the test fails without exactly one). */
static nsm_board_reply request(uint8_t op, uint16_t param_id, float value)
{
    nsm_board_request rq = {op, ++seq, param_id, tu_f32_bits(value)};
    nsm_can_frame f;
    nsm_board_reply rp;
    unsigned n = 0;
    memset(&rp, 0, sizeof rp);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_encode_request(&rq, &f));
    TEST_ASSERT_EQUAL_INT(0, fake_hal_push_rx(&f));
    fake_hal_tx_clear();
    for (int t = 0; t < 100 && n == 0; t++) { /* a user path's check takes 34 ticks (NSM_BOARD_SCAN_POINTS) */
        nsm_app_tick(&app);
        for (size_t i = 0; i < fake_hal_tx_count(); i++) {
            if (nsm_board_decode_reply(fake_hal_tx(i), &rp) == NSM_OK) n++;
        }
    }
    TEST_ASSERT_EQUAL_UINT(1, n);
    TEST_ASSERT_EQUAL_UINT8(op, rp.op);
    TEST_ASSERT_EQUAL_UINT8(seq, rp.seq);
    return rp;
}

static void test_board_codec_matches_the_dbc_golden_vectors(void)
{
    for (unsigned i = 0; i < GOLDEN_REQUEST_COUNT; i++) {
        const golden_request *g = &GOLDEN_REQUEST[i];
        nsm_board_request rq = {g->op, g->seq, g->param_id, tu_f32_bits((float)g->value)}, back;
        nsm_can_frame f;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_encode_request(&rq, &f));
        TEST_ASSERT_EQUAL_HEX32(g->f.id, f.id);
        TEST_ASSERT_EQUAL_UINT8(g->f.dlc, f.dlc);
        TEST_ASSERT_EQUAL_HEX8_ARRAY(g->f.data, f.data, 8);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_decode_request(&f, &back));
        TEST_ASSERT_EQUAL_MEMORY(&rq, &back, sizeof rq);
    }
    for (unsigned i = 0; i < GOLDEN_REPLY_COUNT; i++) {
        const golden_reply *g = &GOLDEN_REPLY[i];
        nsm_board_reply rp = {g->op, g->seq, g->result, g->changes, tu_f32_bits((float)g->value)};
        nsm_can_frame f;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_encode_reply(&rp, &f));
        TEST_ASSERT_EQUAL_HEX32(g->f.id, f.id);
        TEST_ASSERT_EQUAL_HEX8_ARRAY(g->f.data, f.data, 8);
    }
    for (unsigned i = 0; i < GOLDEN_VERSION_COUNT; i++) {
        const golden_version *g = &GOLDEN_VERSION[i];
        nsm_board_version v = {g->protocol_version, g->fw_major, g->fw_minor, g->variant, g->build_id};
        nsm_can_frame f;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_encode_version(&v, &f));
        TEST_ASSERT_EQUAL_HEX32(g->f.id, f.id);
        TEST_ASSERT_EQUAL_HEX8_ARRAY(g->f.data, f.data, 8);
    }
}

static void test_board_get_and_set_a_gain_by_table_id(void)
{
    int kd1 = nsm_param_find("kd1");
    nsm_board_reply r = request(NSM_BOARD_OP_GET_PARAM, (uint16_t)kd1, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_FLOAT_WITHIN(TU_TOL(1e-6, 2e-5), 18.4f, tu_bits_f32(r.value_bits));
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)kd1, 21.5f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_EQUAL_UINT8(1, r.changes);
    TEST_ASSERT_EQUAL_FLOAT(21.5f, tu_bits_f32(r.value_bits));
    TEST_ASSERT_EQUAL_FLOAT(21.5f, (float)tu_d(app.cfg.ctrl.kd[0]));
    r = request(NSM_BOARD_OP_GET_PARAM, (uint16_t)kd1, 0.0f);
    TEST_ASSERT_EQUAL_FLOAT(21.5f, tu_bits_f32(r.value_bits));
    TEST_ASSERT_EQUAL_UINT8(1, r.changes);
}

static void test_board_refuses_out_of_range_unknown_ids_and_bad_combinations(void)
{
    nsm_board_reply r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("kd1"), -1.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_OUT_OF_RANGE, r.result);
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("laps"), 1.5f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_OUT_OF_RANGE, r.result);
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("kd1"), NAN);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_OUT_OF_RANGE, r.result);
    r = request(NSM_BOARD_OP_SET_PARAM, NSM_PARAM_COUNT, 1.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_UNKNOWN_ID, r.result);
    r = request(NSM_BOARD_OP_GET_PARAM, 0xFFFFu, 1.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_UNKNOWN_ID, r.result);
    /* in range, but q1_min above q1_max: the configuration check refuses it, nothing changes */
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("q1_min"), 3.5f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_OUT_OF_RANGE, r.result);
    TEST_ASSERT_FLOAT_WITHIN(1e-4, -3.1f, (float)tu_d(app.cfg.q_min_rad[0]));
    r = request(99, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_UNKNOWN_OP, r.result);
    TEST_ASSERT_EQUAL_UINT8(0, r.changes);
    fake_hal_store_reset(0u); /* a port without a store */
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_NO_STORE, r.result);
    r = request(NSM_BOARD_OP_LOAD, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_NO_STORE, r.result);
}

static void heartbeat(uint8_t axis, uint8_t state)
{
    nsm_proto_heartbeat hb = {0u, state, 0u, 0u};
    nsm_can_frame f;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_heartbeat(axis, &hb, &f));
    TEST_ASSERT_EQUAL_INT(0, fake_hal_push_rx(&f));
}

/* SET a gain, SAVE, restart (nsm_board_boot over the defaults): the gain is back; LOAD restores it after a
 * DEFAULTS; SAVE is refused while a drive is not IDLE, LOAD while running. */
static void test_board_save_restart_load(void)
{
    int kd1 = nsm_param_find("kd1");
    nsm_board_reply r = request(NSM_BOARD_OP_LOAD, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_NO_RECORD, r.result); /* nothing saved yet */
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)kd1, 12.25f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    heartbeat(1u, NSM_AXIS_STATE_IDLE);
    heartbeat(2u, 8u); /* closed loop (another master, or a drive not yet told IDLE) */
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
    TEST_ASSERT_EQUAL_HEX32(0xFFFFFFFFu, fake_hal_store_slot(0u)[0]); /* nothing erased or written */
    heartbeat(2u, NSM_AXIS_STATE_IDLE);
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_EQUAL_FLOAT(1.0f, tu_bits_f32(r.value_bits)); /* the record's sequence number */
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_FLOAT(2.0f, tu_bits_f32(r.value_bits));
    /* restart: the port's defaults, then the store */
    nsm_app_default_config(&cfg);
    cfg.autostart = 0;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_boot(&app, &cfg));
    TEST_ASSERT_EQUAL_UINT8(NSM_CFG_LOADED, app.board.store.status);
    TEST_ASSERT_EQUAL_UINT32(2u, app.board.store.seq);
    nsm_app_tick(&app);
    r = request(NSM_BOARD_OP_GET_PARAM, (uint16_t)kd1, 0.0f);
    TEST_ASSERT_EQUAL_FLOAT(12.25f, tu_bits_f32(r.value_bits));
    r = request(NSM_BOARD_OP_DEFAULTS, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_FLOAT_WITHIN(TU_TOL(1e-6, 2e-5), 18.4f, (float)tu_d(app.cfg.ctrl.kd[0]));
    r = request(NSM_BOARD_OP_LOAD, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_EQUAL_FLOAT(2.0f, tu_bits_f32(r.value_bits));
    TEST_ASSERT_EQUAL_FLOAT(12.25f, (float)tu_d(app.cfg.ctrl.kd[0]));
    r = request(NSM_BOARD_OP_START, 0xFFFFu, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    r = request(NSM_BOARD_OP_LOAD, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
}

/* Both copies bad at boot: the defaults, FAULT / CONFIG_LOST that neither a clear nor a start leaves;
 * a SAVE confirms the configuration, then the clear works. */
static void test_board_lost_config_refuses_to_arm_until_saved(void)
{
    nsm_board_reply r;
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("kd1"), 12.25f);
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    fake_hal_store_slot(0u)[4] ^= 0x10u; /* the only copy corrupt */
    nsm_app_default_config(&cfg);
    cfg.autostart = 1;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_boot(&app, &cfg));
    TEST_ASSERT_EQUAL_UINT8(NSM_CFG_LOST, app.board.store.status);
    TEST_ASSERT_FLOAT_WITHIN(TU_TOL(1e-6, 2e-5), 18.4f, (float)tu_d(app.cfg.ctrl.kd[0]));
    nsm_app_tick(&app);
    TEST_ASSERT_EQUAL_INT(NSM_APP_FAULT, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_CONFIG_LOST, nsm_app_get_fault(&app));
    for (int t = 0; t < 5; t++) nsm_app_tick(&app);
    r = request(NSM_BOARD_OP_CLEAR_FAULTS, 0, 0.0f);
    for (int t = 0; t < 5; t++) nsm_app_tick(&app);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_CONFIG_LOST, nsm_app_get_fault(&app));
    r = request(NSM_BOARD_OP_START, 0xFFFFu, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
    heartbeat(1u, NSM_AXIS_STATE_IDLE);
    heartbeat(2u, NSM_AXIS_STATE_IDLE);
    r = request(NSM_BOARD_OP_SAVE, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    r = request(NSM_BOARD_OP_CLEAR_FAULTS, 0, 0.0f);
    for (int t = 0; t < 5; t++) nsm_app_tick(&app);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
}

static nsm_board_reply set(const char *name, float value)
{
    return request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find(name), value);
}

/* Push one request; the ticks until its reply (0 if none within max_ticks), the reply in *rp. */
static int ticks_to_reply(uint8_t op, const char *name, float value, int max_ticks, nsm_board_reply *rp)
{
    nsm_board_request rq = {op, ++seq, (uint16_t)nsm_param_find(name), tu_f32_bits(value)};
    nsm_can_frame f;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_board_encode_request(&rq, &f));
    TEST_ASSERT_EQUAL_INT(0, fake_hal_push_rx(&f));
    for (int t = 1; t <= max_ticks; t++) {
        fake_hal_tx_clear();
        nsm_app_tick(&app);
        for (size_t i = 0; i < fake_hal_tx_count(); i++) {
            if (nsm_board_decode_reply(fake_hal_tx(i), rp) == NSM_OK && rp->seq == seq) return t;
        }
    }
    return 0;
}

static void test_board_checks_a_user_path_over_ticks_and_then_tracks_it(void)
{
    /* the check of a user path is spread over ticks (NSM_BOARD_SCAN_POINTS per tick): the write is answered after
     * about 67 / 2 ticks; meanwhile a write is refused, a read served, nothing changed; then the path is the one the
     * app tracks (before, a user path set over the protocol replaced the tracked path only at the next init) */
    nsm_board_reply r, r2;
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_ax", 0.55f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_ay", -0.05f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_bx", 0.45f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_by", 0.08f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_v_max", 0.2f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_a_max", 0.05f).result);
    TEST_ASSERT_EQUAL_INT(NSM_TRAJ_CIRCLE, app.cfg.path.kind); /* path_type 0: the paper's circle */
    TEST_ASSERT_EQUAL_INT(0, ticks_to_reply(NSM_BOARD_OP_SET_PARAM, "path_type", 2.0f, 10, &r)); /* pending */
    TEST_ASSERT_EQUAL_INT(1, ticks_to_reply(NSM_BOARD_OP_SET_PARAM, "kd1", 12.0f, 1, &r2));
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r2.result);
    TEST_ASSERT_EQUAL_INT(1, ticks_to_reply(NSM_BOARD_OP_GET_PARAM, "path_type", 0.0f, 1, &r2));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, tu_bits_f32(r2.value_bits));
    TEST_ASSERT_EQUAL_INT(NSM_TRAJ_CIRCLE, app.cfg.path.kind);
    seq--; /* wait for the path_type write's reply */
    {
        int t = 12;
        int got = 0;
        for (; t < 60 && !got; t++) {
            fake_hal_tx_clear();
            nsm_app_tick(&app);
            for (size_t i = 0; i < fake_hal_tx_count(); i++) {
                if (nsm_board_decode_reply(fake_hal_tx(i), &r) == NSM_OK && r.op == NSM_BOARD_OP_SET_PARAM) got = 1;
            }
        }
        TEST_ASSERT_TRUE(got);
        TEST_ASSERT_TRUE(t >= 30 && t <= 40); /* 67 points, 2 per tick */
    }
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_EQUAL_INT(NSM_TRAJ_LINE, app.cfg.path.kind);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_type", 0.0f).result);
}

static void test_board_says_why_it_refuses_a_path(void)
{
    /* a circle at the paper's place is accepted; each change that makes it refused answers the path's reason
     * (Result 6 + nsm_path_reason) and changes nothing */
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_ax", 0.5f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_radius", 0.1f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_period_s", 2.5f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("path_type", 1.0f).result);
    TEST_ASSERT_EQUAL_INT(NSM_TRAJ_CIRCLE, app.cfg.path.kind);
    nsm_board_reply r = set("path_ax", 0.75f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_PATH_WORKSPACE, r.result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_NO_STORE + NSM_PATH_WORKSPACE, r.result);
    TEST_ASSERT_FLOAT_WITHIN(1e-4, 0.5f, (float)tu_d(app.cfg.user_path.a_m.v[0]));
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_PATH_TOO_FAST, set("path_period_s", 0.5f).result); /* the torque limits */
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_PATH_BAD_ARG, set("path_period_s", 0.0f).result);
    /* the paper's 90% (k = 0.1): the paper's circle still passes with the tuned gains, a faster one is refused */
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, set("est_scale", 0.1f).result);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_PATH_ENVELOPE, set("path_period_s", 2.0f).result);
    TEST_ASSERT_EQUAL_UINT8(5, app.board.changes);
    /* a configuration error that is not the path's stays OUT_OF_RANGE */
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_OUT_OF_RANGE, set("q1_min", 3.5f).result);
}

static void test_board_start_stop_and_writes_refused_while_running(void)
{
    nsm_board_reply r = request(NSM_BOARD_OP_START, 0xFFFFu, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_TRUE(app.run);
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("kd1"), 20.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
    r = request(NSM_BOARD_OP_START, 0xFFFFu, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
    r = request(NSM_BOARD_OP_GET_PARAM, (uint16_t)nsm_param_find("kd1"), 0.0f); /* reads always work */
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    r = request(NSM_BOARD_OP_STOP, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_FALSE(app.run);
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    /* start with law PD (2) and preset robust (3) */
    r = request(NSM_BOARD_OP_START, (uint16_t)(2u | 3u << 8), 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_EQUAL_INT(NSM_LAW_PD, app.cfg.ctrl.law);
    r = request(NSM_BOARD_OP_STOP, 0, 0.0f);
    r = request(NSM_BOARD_OP_START, (uint16_t)(9u | 0xFFu << 8), 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_OUT_OF_RANGE, r.result);
}

static void test_board_estop_latches_clear_leaves_and_start_is_refused_in_fault(void)
{
    nsm_board_reply r = request(NSM_BOARD_OP_ESTOP, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    nsm_app_tick(&app);
    TEST_ASSERT_EQUAL_INT(NSM_APP_FAULT, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_ESTOP, nsm_app_get_fault(&app));
    r = request(NSM_BOARD_OP_START, 0xFFFFu, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, r.result);
    /* writes are allowed in FAULT (motors off) and keep the fault latched */
    r = request(NSM_BOARD_OP_SET_PARAM, (uint16_t)nsm_param_find("kd2"), 3.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_ESTOP, nsm_app_get_fault(&app));
    for (int i = 0; i < 5; i++) nsm_app_tick(&app); /* the IDLE and Estop frames go out */
    r = request(NSM_BOARD_OP_CLEAR_FAULTS, 0, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    nsm_app_tick(&app);
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
}

static void test_board_version_reply_then_version_frame(void)
{
    nsm_board_reply r = request(NSM_BOARD_OP_VERSION, 0, 0.0f);
    nsm_board_version v;
    int found = 0;
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_ACCEPTED, r.result);
    for (size_t i = 0; i < fake_hal_tx_count(); i++) {
        if (nsm_board_decode_version(fake_hal_tx(i), &v) == NSM_OK) found = 1;
    }
    TEST_ASSERT_TRUE(found);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_PROTOCOL_VERSION, v.protocol_version);
    TEST_ASSERT_EQUAL_UINT8(TU_FIXED ? 1 : 0, v.variant);
}

static void test_board_node_collision_refuses_start(void)
{
    nsm_can_frame f;
    memset(&f, 0, sizeof f);
    f.id = NSM_PROTO_BOARD_STATUS_ID; /* a heartbeat of a drive set to node 16 */
    f.dlc = 8;
    TEST_ASSERT_EQUAL_INT(0, fake_hal_push_rx(&f));
    nsm_app_tick(&app);
    TEST_ASSERT_EQUAL_UINT32(1, nsm_app_get_counters(&app)->rx_node_collision);
    TEST_ASSERT_EQUAL_UINT8(NSM_BOARD_REFUSED_STATE, request(NSM_BOARD_OP_START, 0xFFFFu, 0.0f).result);
}

static void test_board_config_rejects_a_drive_node(void)
{
    nsm_app_config c;
    nsm_app_default_config(&c);
    c.board_node = 1u;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_app_config_check(&c));
    c.board_node = NSM_PROTO_BOARD_NODE;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_config_check(&c));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_board_codec_matches_the_dbc_golden_vectors);
    RUN_TEST(test_board_get_and_set_a_gain_by_table_id);
    RUN_TEST(test_board_refuses_out_of_range_unknown_ids_and_bad_combinations);
    RUN_TEST(test_board_says_why_it_refuses_a_path);
    RUN_TEST(test_board_checks_a_user_path_over_ticks_and_then_tracks_it);
    RUN_TEST(test_board_start_stop_and_writes_refused_while_running);
    RUN_TEST(test_board_estop_latches_clear_leaves_and_start_is_refused_in_fault);
    RUN_TEST(test_board_version_reply_then_version_frame);
    RUN_TEST(test_board_node_collision_refuses_start);
    RUN_TEST(test_board_config_rejects_a_drive_node);
    RUN_TEST(test_board_save_restart_load);
    RUN_TEST(test_board_lost_config_refuses_to_arm_until_saved);
    return UNITY_END();
}
