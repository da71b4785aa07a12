/* Unity tests of the firmware application (nsm_app) end to end: a fake HAL
 * (tests/support/fake_hal.h) carries frames built with the codec between the
 * application and two emulated drives (ODrive-like: IDLE on boot, closed loop
 * on request, 10 ms torque watchdog, estop, clear errors, heartbeat every
 * 10 ms, encoder estimates every 1 ms). One test closes the loop over the
 * analytic arm model (tests/support/arm_model.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "arm_model.h"
#include "fake_hal.h"
#include "nsm_app.h"
#include "nsm_proto.h"
#include "test_util.h"
#include "unity.h"


/* ---------------------------------------------------------------- emulated drives */

typedef struct {
    int hb_on, enc_on;          /* emit heartbeats / encoder estimates */
    int obey_closed_loop;       /* go to closed loop when asked */
    int watchdog_on;            /* 10 ms torque watchdog while in closed loop */
    uint8_t state;              /* ODrive axis state */
    uint32_t error;             /* ODrive axis error bits */
    double q_rad, qd_rad_s;     /* measured joint */
    unsigned since_torque;      /* ticks since the last torque frame */
    double tau_Nm;              /* last torque command */
    unsigned n_torque, n_idle, n_closed, n_estop, n_clear, n_mode;
    uint32_t mode_control, mode_input;
    int nan_next;               /* next encoder frame carries a NaN position */
    unsigned ignore_idle;       /* Set_Axis_State(IDLE) requests still to ignore (counted in n_idle) */
} sim_drive;

#define TICK_FRAMES_MAX 64
static nsm_app app;
static nsm_app_config cfg;
static sim_drive drv[2];
static unsigned tick_no;
static nsm_can_frame tick_tx[TICK_FRAMES_MAX]; /* what the board sent in the last tick */
static size_t tick_tx_n;
static int use_plant;
static nsm_can_frame extra_rx[4]; /* frames the next tick delivers after the drives' own (late, forged) */
static size_t extra_rx_n;
static arm_params plant;
static arm_state plant_state;

static const double Q1 = 0.3, Q2 = 1.2; /* end effector at r = 0.707 m, well conditioned */

static void drive_reset(sim_drive *d, double q)
{
    memset(d, 0, sizeof *d);
    d->hb_on = d->enc_on = 1;
    d->obey_closed_loop = 1;
    d->watchdog_on = 1;
    d->state = NSM_AXIS_STATE_IDLE;
    d->q_rad = q;
}

static void test_config(nsm_app_config *c)
{
    nsm_app_default_config(c);
    c->approach_us = 20000u; /* 20 ticks */
    c->hold_us = 10000u;     /* 10 ticks */
    c->track_err_max_m = 0;  /* the emulated drives do not follow the torque (no arm) */
    c->mon.sat_duty_max = 0; /* nor does the loop monitor apply (test_loopmon; the closed-loop tests below) */
    c->mon.osc_max_frac = 0;
    c->mon.div_ratio = 0;
}

void setUp(void)
{
    fake_hal_reset();
    drive_reset(&drv[0], Q1);
    drive_reset(&drv[1], Q2);
    tick_no = 0;
    tick_tx_n = 0;
    extra_rx_n = 0;
    use_plant = 0;
    test_config(&cfg);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_init(&app, &cfg));
}

void tearDown(void) {}

static void reinit(void) { TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_init(&app, &cfg)); }

/* Worst-case bits of a classic CAN frame with an 11-bit id (docs/protocol.md, bus load budget). */
static unsigned long frame_bits(const nsm_can_frame *f)
{
    unsigned long n = f->dlc;
    return 47ul + 8ul * n + (34ul + 8ul * n - 1ul) / 4ul;
}

static unsigned long bits_from_drives, bits_from_board;

static void push(const nsm_can_frame *f)
{
    TEST_ASSERT_EQUAL_INT(0, fake_hal_push_rx(f));
    bits_from_drives += frame_bits(f);
}

static void drive_emit(unsigned i)
{
    sim_drive *d = &drv[i];
    uint8_t axis = (uint8_t)(i + 1u);
    nsm_can_frame f;
    if (d->enc_on) {
        nsm_proto_encoder e;
        e.pos_rad = nsm_acc_from_double(d->q_rad);
        e.vel_rad_s = tu_r(d->qd_rad_s);
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_encoder(axis, &e, &f));
        if (d->nan_next) {
            f.data[0] = 0x00;
            f.data[1] = 0x00;
            f.data[2] = 0xC0;
            f.data[3] = 0x7F;
            d->nan_next = 0;
        }
        push(&f);
    }
    /* heartbeats every 10 ms, drive 2 half a period after drive 1 */
    if (d->hb_on && tick_no % 10u == 5u * i) {
        nsm_proto_heartbeat hb = {d->error, d->state, 0, 0};
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_heartbeat(axis, &hb, &f));
        push(&f);
    }
}

static void drive_consume(const nsm_can_frame *f)
{
    nsm_proto_addr a;
    if (nsm_proto_classify(f->id, &a) != NSM_OK || a.axis == NSM_PROTO_AXIS_BOARD) return;
    sim_drive *d = &drv[a.axis - 1u];
    uint8_t axis;
    switch (a.cmd) {
    case NSM_CMD_SET_INPUT_TORQUE: {
        nsm_real tau;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_torque(f, &axis, &tau));
        d->tau_Nm = tu_d(tau);
        d->since_torque = 0;
        d->n_torque++;
        break;
    }
    case NSM_CMD_SET_AXIS_STATE: {
        uint32_t st;
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_set_axis_state(f, &axis, &st));
        if (st == NSM_AXIS_STATE_IDLE) {
            d->n_idle++;
            if (d->ignore_idle > 0u)
                d->ignore_idle--;
            else
                d->state = NSM_AXIS_STATE_IDLE;
        } else if (st == NSM_AXIS_STATE_CLOSED_LOOP_CONTROL) {
            d->n_closed++;
            if (d->obey_closed_loop && d->error == 0u) {
                d->state = NSM_AXIS_STATE_CLOSED_LOOP_CONTROL;
                d->since_torque = 0;
            }
        }
        break;
    }
    case NSM_CMD_SET_CONTROLLER_MODE:
        TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_controller_mode(f, &axis, &d->mode_control, &d->mode_input));
        d->n_mode++;
        break;
    case NSM_CMD_ESTOP:
        d->n_estop++;
        d->state = NSM_AXIS_STATE_IDLE;
        d->error |= NSM_AXIS_ERROR_ESTOP_REQUESTED;
        break;
    case NSM_CMD_CLEAR_ERRORS:
        d->n_clear++;
        d->error = 0;
        break;
    default:
        break;
    }
}

static void push_extra(const nsm_can_frame *f)
{
    TEST_ASSERT_TRUE(extra_rx_n < sizeof extra_rx / sizeof extra_rx[0]);
    extra_rx[extra_rx_n++] = *f;
}

/* One millisecond: drives send, the board ticks, drives act on what it sent. */
static void sim_tick(void)
{
    for (unsigned i = 0; i < 2; i++) drive_emit(i);
    for (size_t k = 0; k < extra_rx_n; k++) push(&extra_rx[k]);
    extra_rx_n = 0;
    nsm_app_tick(&app);
    tick_tx_n = fake_hal_tx_count();
    TEST_ASSERT_TRUE(tick_tx_n <= TICK_FRAMES_MAX);
    for (size_t k = 0; k < tick_tx_n; k++) {
        tick_tx[k] = *fake_hal_tx(k);
        bits_from_board += frame_bits(&tick_tx[k]);
        drive_consume(&tick_tx[k]);
    }
    fake_hal_tx_clear();
    for (unsigned i = 0; i < 2; i++) {
        sim_drive *d = &drv[i];
        if (d->state != NSM_AXIS_STATE_CLOSED_LOOP_CONTROL) continue;
        if (d->watchdog_on && ++d->since_torque > 10u) {
            d->state = NSM_AXIS_STATE_IDLE;
            d->error |= NSM_AXIS_ERROR_WATCHDOG_TIMER_EXPIRED;
        }
    }
    if (use_plant) {
        double tau[2];
        for (unsigned i = 0; i < 2; i++)
            tau[i] = drv[i].state == NSM_AXIS_STATE_CLOSED_LOOP_CONTROL ? drv[i].tau_Nm : 0.0;
        arm_model_step(&plant, &plant_state, tau, 1e-3, 4);
        for (unsigned i = 0; i < 2; i++) {
            drv[i].q_rad = plant_state.q[i];
            drv[i].qd_rad_s = plant_state.qd[i];
        }
    }
    tick_no++;
}

static void run(unsigned n)
{
    for (unsigned i = 0; i < n; i++) sim_tick();
}

/* Tick until the state is s; returns the number of ticks taken (fails after max). */
static unsigned run_until(nsm_app_state s, unsigned max)
{
    for (unsigned i = 1; i <= max; i++) {
        sim_tick();
        if (nsm_app_get_state(&app) == s) return i;
    }
    char msg[120];
    (void)snprintf(msg, sizeof msg, "state %s not reached in %u ticks (now %s, fault %d)", nsm_app_state_name(s), max,
                   nsm_app_state_name(nsm_app_get_state(&app)), (int)nsm_app_get_fault(&app));
    TEST_FAIL_MESSAGE(msg);
    return 0;
}

/* ---- inspecting what the board sent in the last tick ---- */

static unsigned count_id(uint32_t id)
{
    unsigned n = 0;
    for (size_t k = 0; k < tick_tx_n; k++) n += tick_tx[k].id == id;
    return n;
}

static const nsm_can_frame *find_id(uint32_t id)
{
    for (size_t k = 0; k < tick_tx_n; k++)
        if (tick_tx[k].id == id) return &tick_tx[k];
    return NULL;
}

static uint32_t id_of(uint8_t axis, uint8_t cmd) { return nsm_proto_id(axis, cmd); }

/* Torque sent to axis in the last tick; fails unless exactly one torque frame went out. */
static double torque_sent(uint8_t axis)
{
    uint32_t id = id_of(axis, NSM_CMD_SET_INPUT_TORQUE);
    TEST_ASSERT_EQUAL_UINT_MESSAGE(1, count_id(id), "one torque frame per drive per tick");
    nsm_real tau;
    uint8_t ax;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_torque(find_id(id), &ax, &tau));
    return tu_d(tau);
}

/* Every torque frame of the last tick is zero, and each drive got one unless
 * the tick's frame budget (cfg.tx_frames_per_tick) was taken by commands. */
static void assert_zero_torque_both(void)
{
    for (uint8_t ax = 1; ax <= 2; ax++) {
        uint32_t id = id_of(ax, NSM_CMD_SET_INPUT_TORQUE);
        if (count_id(id) == 0u) {
            TEST_ASSERT_EQUAL_UINT_MESSAGE(cfg.tx_frames_per_tick, tick_tx_n, "torque frame missing without a full tick");
            TEST_ASSERT_TRUE_MESSAGE(tick_tx[0].id != id_of(ax, NSM_CMD_SET_INPUT_TORQUE), "order");
            continue;
        }
        TEST_ASSERT_EQUAL_DOUBLE(0.0, torque_sent(ax));
    }
}

static uint32_t axis_state_sent(uint8_t axis)
{
    const nsm_can_frame *f = find_id(id_of(axis, NSM_CMD_SET_AXIS_STATE));
    uint32_t st;
    uint8_t ax;
    if (f == NULL) return 0xFFFFFFFFu;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_set_axis_state(f, &ax, &st));
    return st;
}

static int last_status(nsm_proto_status *st)
{
    const nsm_can_frame *f = find_id(NSM_PROTO_BOARD_STATUS_ID);
    if (f == NULL) return 0;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_status(f, st));
    return 1;
}

/* Run until a tick that carries Board_Status, and decode it. */
static nsm_proto_status next_status(void)
{
    nsm_proto_status st;
    for (unsigned i = 0; i < 20; i++) {
        sim_tick();
        if (last_status(&st)) return st;
    }
    TEST_FAIL_MESSAGE("no Board_Status in 20 ticks");
    memset(&st, 0, sizeof st);
    return st;
}

static unsigned to_tracking(void) { return run_until(NSM_APP_TRACKING, 200); }

static void assert_fault(nsm_fault code)
{
    TEST_ASSERT_EQUAL_STRING("FAULT", nsm_app_state_name(nsm_app_get_state(&app)));
    TEST_ASSERT_NOT_EQUAL(0, strcmp("?", nsm_app_fault_name(nsm_app_get_fault(&app)))); /* a named code */
    TEST_ASSERT_EQUAL_STRING("?", nsm_app_fault_name((nsm_fault)99));
    TEST_ASSERT_EQUAL_INT(code, nsm_app_get_fault(&app));
}

/* ---------------------------------------------------------------- start-up */

static void test_app_boot_then_wait_drives_sends_no_drive_commands(void)
{
    TEST_ASSERT_EQUAL_INT(NSM_APP_BOOT, nsm_app_get_state(&app));
    drv[0].hb_on = drv[1].hb_on = 0;
    drv[0].enc_on = drv[1].enc_on = 0;
    sim_tick();
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    for (unsigned i = 0; i < 200; i++) {
        sim_tick();
        for (size_t k = 0; k < tick_tx_n; k++)
            TEST_ASSERT_TRUE_MESSAGE(tick_tx[k].id >= 0x200u, "only board frames while waiting for the drives");
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_torque + drv[1].n_torque + drv[0].n_closed + drv[1].n_closed);
}

static void test_app_enables_only_after_both_heartbeats(void)
{
    drv[1].hb_on = 0;
    run(100);
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_mode + drv[0].n_closed + drv[1].n_mode + drv[1].n_closed);
    drv[1].hb_on = 1; /* its next heartbeat is at tick 105 */
    TEST_ASSERT_EQUAL_UINT(6, run_until(NSM_APP_ENABLING, 20));
    /* the entry tick feeds the torque watchdogs; mode next tick, closed loop after it */
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_mode + drv[1].n_mode);
    sim_tick();
    TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(1, NSM_CMD_SET_CONTROLLER_MODE)));
    TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(2, NSM_CMD_SET_CONTROLLER_MODE)));
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_closed + drv[1].n_closed);
    TEST_ASSERT_EQUAL_UINT32(NSM_CONTROL_MODE_TORQUE, drv[0].mode_control);
    TEST_ASSERT_EQUAL_UINT32(NSM_INPUT_MODE_PASSTHROUGH, drv[0].mode_input);
    TEST_ASSERT_EQUAL_UINT32(NSM_CONTROL_MODE_TORQUE, drv[1].mode_control);
    TEST_ASSERT_EQUAL_UINT32(NSM_INPUT_MODE_PASSTHROUGH, drv[1].mode_input);
    assert_zero_torque_both();
    sim_tick();
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, axis_state_sent(1));
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, axis_state_sent(2));
    assert_zero_torque_both();
    /* APPROACH once both heartbeats report closed loop (drive 2's at tick 115) */
    TEST_ASSERT_EQUAL_UINT(8, run_until(NSM_APP_APPROACH, 20));
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_closed);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_closed);
}

static void test_app_waits_for_both_encoder_streams(void)
{
    drv[0].enc_on = 0;
    run(100);
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    drv[0].enc_on = 1;
    run_until(NSM_APP_ENABLING, 20);
}

static void test_app_does_not_enable_a_drive_reporting_an_error(void)
{
    drv[1].error = NSM_AXIS_ERROR_WATCHDOG_TIMER_EXPIRED;
    run(100);
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_UINT(0, drv[1].n_clear);
    /* an explicit clear from WAIT_DRIVES sends Clear_Errors, then the drives enable */
    nsm_app_clear_faults(&app);
    sim_tick();
    sim_tick();
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_clear);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_clear);
    run_until(NSM_APP_APPROACH, 40);
}

static void test_app_enable_timeout_faults_and_idles(void)
{
    drv[0].obey_closed_loop = 0;
    run_until(NSM_APP_ENABLING, 20);
    unsigned n = run_until(NSM_APP_FAULT, 1000);
    TEST_ASSERT_EQUAL_UINT(cfg.enable_timeout_ticks, n);
    assert_fault(NSM_FAULT_ENABLE_TIMEOUT);
    assert_zero_torque_both();
    sim_tick();
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(1));
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(2));
}

static void test_app_enabling_feeds_the_drive_watchdog_every_tick(void)
{
    run_until(NSM_APP_ENABLING, 20);
    while (nsm_app_get_state(&app) == NSM_APP_ENABLING) {
        assert_zero_torque_both();
        sim_tick();
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_APPROACH, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_HEX32(0, drv[0].error | drv[1].error);
}

/* ---------------------------------------------------------------- running */

static void test_app_runs_approach_hold_tracking_with_one_step_per_tick(void)
{
    run_until(NSM_APP_APPROACH, 40);
    uint32_t steps0 = nsm_app_get_counters(&app)->ctrl_steps;
    /* the entry tick plans the approach and holds zero torque; control starts with the next tick */
    TEST_ASSERT_EQUAL_UINT32(0, steps0);
    assert_zero_torque_both();
    /* 20 controlled approach ticks, then 10 hold ticks */
    TEST_ASSERT_EQUAL_UINT(20, run_until(NSM_APP_HOLD, 40));
    TEST_ASSERT_EQUAL_UINT(10, run_until(NSM_APP_TRACKING, 40));
    for (unsigned i = 0; i < 100; i++) {
        sim_tick();
        torque_sent(1);
        torque_sent(2);
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    const nsm_app_counters *c = nsm_app_get_counters(&app);
    TEST_ASSERT_EQUAL_UINT32(steps0 + 20 + 10 + 100, c->ctrl_steps);
    TEST_ASSERT_EQUAL_UINT32(0, c->torque_holds + c->torque_zeroed + c->rx_malformed + c->rx_unknown);
    /* the sent torque is the controller's output */
    TEST_ASSERT_EQUAL_DOUBLE(tu_d(nsm_app_last_output(&app)->tau_Nm.v[0]), drv[0].tau_Nm);
    TEST_ASSERT_EQUAL_DOUBLE(tu_d(nsm_app_last_output(&app)->tau_Nm.v[1]), drv[1].tau_Nm);
    TEST_ASSERT_EQUAL_DOUBLE(tu_d(nsm_app_torque_cmd(&app).v[1]), drv[1].tau_Nm);
}

static void test_app_approach_ends_at_the_path_start_plus_offset(void)
{
    cfg.start_offset_m.v[0] = tu_r(0.03);
    cfg.start_offset_m.v[1] = tu_r(-0.02);
    reinit();
    run_until(NSM_APP_HOLD, 100);
    /* the circle starts at (0.6, 0); the hold reference is the approach target */
    sim_tick();
    const nsm_traj_sample *r = nsm_app_last_reference(&app);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.63, nsm_acc_to_double(r->x_m.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, -0.02, nsm_acc_to_double(r->x_m.v[1]));
}

static void test_app_a_loop_held_at_its_torque_limit_latches_torque_saturation(void)
{
    /* The emulated drives do not move: the controller's torque climbs to its limit and stays there.
     * With the loop monitor on, TORQUE_SATURATION latches once its settle time has passed and the
     * filtered duty crosses 0.25 (1 - 0.995^n > 0.25: n = 58 saturated ticks), zero torque at once. */
    nsm_app_config def;
    unsigned n;
    nsm_app_default_config(&def);
    cfg.mon = def.mon;
    cfg.mon.settle_ticks = 100u;
    reinit();
    run_until(NSM_APP_TRACKING, 5000);
    n = run_until(NSM_APP_FAULT, 2000);
    assert_fault(NSM_FAULT_TORQUE_SATURATION);
    assert_zero_torque_both();
    TEST_ASSERT_TRUE(n > 100u && n < 100u + 500u); /* within half a second of the settle time */
    TEST_ASSERT_EQUAL_STRING("TORQUE_SATURATION", nsm_app_fault_name(NSM_FAULT_TORQUE_SATURATION));
    TEST_ASSERT_EQUAL_STRING("TRACKING_DIVERGED", nsm_app_fault_name(NSM_FAULT_TRACKING_DIVERGED));
}

static void test_app_a_hold_at_its_torque_limit_latches_torque_saturation(void)
{
    /* The loop monitor runs in HOLD too, armed at once (no divergence check there): a hold against drives that
     * do not move saturates and faults within ~60 saturated ticks of the filtered duty (0.25), in HOLD. Before
     * issue #12's change the monitor ran in TRACKING only and this hold ran at the limit silently. */
    nsm_app_config def;
    unsigned n;
    nsm_app_default_config(&def);
    cfg.mon = def.mon;
    cfg.mon.settle_ticks = 100000u; /* TRACKING would arm only after 100 s: the fault is the hold's */
    cfg.hold_us = 2000000u;
    reinit();
    run_until(NSM_APP_HOLD, 100);
    n = run_until(NSM_APP_FAULT, 2000);
    assert_fault(NSM_FAULT_TORQUE_SATURATION);
    assert_zero_torque_both();
    /* saturated from the approach's second step: the duty (1 - 0.99^(N/2), a filter update every other tick with
     * dt / tau = 2 ms / 0.2 s) crosses 0.25 after N = 58 ticks, 20 of them in the approach: ~39 ticks into HOLD
     * (a filter time constant off by 30x, as the fixed build's was, faults in the approach) */
    TEST_ASSERT_TRUE(n >= 30u && n <= 50u);
}

static void test_app_the_hold_after_the_path_latches_torque_saturation(void)
{
    /* After the laps (STOPPED: the end point held) the monitor restarts and arms mon.settle_ticks later, with every
     * check: the drives do not move, the torque sits at its limit, TORQUE_SATURATION. The tracking phase is shorter
     * than settle_ticks, so it never arms there. */
    nsm_app_config def;
    unsigned n;
    nsm_app_default_config(&def);
    cfg.mon = def.mon;
    cfg.mon.settle_ticks = 3000u;
    cfg.laps = 1;
    cfg.hold_us = 0u;
    reinit();
    run_until(NSM_APP_TRACKING, 100);
    TEST_ASSERT_EQUAL_UINT(2500, run_until(NSM_APP_STOPPED, 3000));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
    n = run_until(NSM_APP_FAULT, 5000);
    assert_fault(NSM_FAULT_TORQUE_SATURATION);
    assert_zero_torque_both();
    TEST_ASSERT_TRUE(n > 3000u && n < 3000u + 500u); /* armed after settle_ticks, then within half a second */
}

static void test_app_gives_the_controller_its_drives_velocity_bandwidth(void)
{
    /* The encoder schedule's velocity filter depends on the drives' velocity estimate (vel_bw): a 2^16-count encoder
     * behind a 1000 rad/s PLL gets the 60 rad/s filter, behind a 300 rad/s PLL none (the gains are halved in both). */
    nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg.ctrl);
    cfg.ctrl.enc_cpr = 65536u;
    cfg.vel_est_bw_rad_s = tu_r(1000.0);
    reinit();
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 60.0, tu_d(app.ctrl.cfg.vel_lpf_rad_s));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 25.6, tu_d(app.ctrl.cfg.alpha[0]));
    cfg.vel_est_bw_rad_s = tu_r(300.0);
    reinit();
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 0.0, tu_d(app.ctrl.cfg.vel_lpf_rad_s));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 25.6, tu_d(app.ctrl.cfg.alpha[0]));
    cfg.vel_est_bw_rad_s = tu_r(1000.0);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_app_reconfigure(&app, &cfg));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 60.0, tu_d(app.ctrl.cfg.vel_lpf_rad_s));
}

static void test_app_stops_after_the_laps_and_holds_the_end_point(void)
{
    cfg.laps = 1;
    reinit();
    to_tracking();
    TEST_ASSERT_EQUAL_UINT(2500, run_until(NSM_APP_STOPPED, 3000));
    for (unsigned i = 0; i < 50; i++) {
        sim_tick();
        torque_sent(1);
        torque_sent(2);
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_STOPPED, nsm_app_get_state(&app));
    const nsm_traj_sample *r = nsm_app_last_reference(&app);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 0.6, nsm_acc_to_double(r->x_m.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 0.0, nsm_acc_to_double(r->x_m.v[1]));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, tu_d(r->xd_m_s.v[0]));
}

/* The housekeeping part evaluates the next step's reference ahead of the control part that uses it. Each step's
 * reference is the segment's sample at that step's own time, as a fresh evaluation gives it, through every segment
 * change (approach, hold, tracking, stopped), and every step took the sample evaluated ahead. */
static void test_app_each_step_uses_the_reference_of_its_own_time(void)
{
    static nsm_app before; /* the application as the tick found it */
    unsigned steps = 0, ahead = 0;
    cfg.laps = 1;
    cfg.path.duration_us = 100000u; /* a 100 ms lap */
    reinit();
    for (unsigned k = 0; k < 250; k++) {
        before = app;
        uint32_t n0 = nsm_app_get_counters(&app)->ctrl_steps;
        sim_tick();
        if (nsm_app_get_counters(&app)->ctrl_steps != n0 + 1u) continue;
        TEST_ASSERT_TRUE(before.state == NSM_APP_APPROACH || before.state == NSM_APP_HOLD ||
                         before.state == NSM_APP_TRACKING || before.state == NSM_APP_STOPPED);
        uint64_t pre = before.return_ticks + before.settle_ticks; /* no return or settle here: 0 */
        uint64_t t_us = (before.state == NSM_APP_APPROACH ? before.seg_ticks - pre : before.seg_ticks) * cfg.tick_us;
        nsm_traj_sample exp;
        nsm_traj_eval(&before.seg, t_us, &exp);
        const nsm_traj_sample *r = nsm_app_last_reference(&app);
        for (unsigned i = 0; i < 2u; i++) {
            TEST_ASSERT_TRUE(exp.x_m.v[i] == r->x_m.v[i]);
            TEST_ASSERT_TRUE(exp.xd_m_s.v[i] == r->xd_m_s.v[i]);
            TEST_ASSERT_TRUE(exp.xdd_m_s2.v[i] == r->xdd_m_s2.v[i]);
        }
        steps++;
        ahead += before.ref_next_valid && before.ref_next_t_us == t_us;
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_STOPPED, nsm_app_get_state(&app));
    TEST_ASSERT_TRUE(steps > 200u); /* 20 approach + 10 hold + 100 tracking + stopped ticks */
    TEST_ASSERT_EQUAL_UINT(steps, ahead);
}

static void test_app_tracks_the_circle_on_the_arm_model(void)
{
    double x0[2] = {0.55, 0.05}, q0[2];
    arm_model_table1(&plant);
    TEST_ASSERT_EQUAL_INT(1, arm_model_ik(&plant, x0, q0));
    memset(&plant_state, 0, sizeof plant_state);
    plant_state.q[0] = q0[0];
    plant_state.q[1] = q0[1];
    drv[0].q_rad = q0[0];
    drv[1].q_rad = q0[1];
    use_plant = 1;
    cfg.approach_us = 1000000u;
    cfg.hold_us = 200000u;
    cfg.laps = 2;
    {
        nsm_app_config def; /* a real loop: the loop monitor with its defaults must not trip on it */
        nsm_app_default_config(&def);
        cfg.mon = def.mon;
    }
    reinit();
    run_until(NSM_APP_TRACKING, 1300);
    run(2500); /* first lap: convergence */
    double worst = 0.0;
    for (unsigned i = 0; i < 2499; i++) { /* second lap, from the true plant */
        double x[2];
        sim_tick();
        const nsm_traj_sample *r = nsm_app_last_reference(&app);
        arm_model_fk(&plant, plant_state.q, x);
        worst = fmax(worst, hypot(x[0] - nsm_acc_to_double(r->x_m.v[0]), x[1] - nsm_acc_to_double(r->x_m.v[1])));
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    sim_tick();
    TEST_ASSERT_EQUAL_INT_MESSAGE(NSM_APP_STOPPED, nsm_app_get_state(&app), nsm_app_state_name(nsm_app_get_state(&app)));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
    run(2000); /* the loop monitor arms 1 s into STOPPED: a healthy hold does not trip it */
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
    TEST_ASSERT_EQUAL_INT(NSM_APP_STOPPED, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_HEX32(0, drv[0].error | drv[1].error);
    TU_ASSERT_BELOW(worst, 1e-3); /* seen: 0.25 mm in both builds */
    double x[2];
    arm_model_fk(&plant, plant_state.q, x);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.6, x[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, 0.0, x[1]);
}

/* A vertical plane with the envelope preset (its 1 s gravity settle) on the arm model, payload mp_kg at the tip: the
 * state and fault 1.2 s after entering APPROACH; *fault_tick the ticks from APPROACH to a fault (0: none). */
static nsm_app_state settle_vertical(double mp_kg, unsigned *fault_tick)
{
    double x0[2] = {0.6, 0.0}, q0[2];
    arm_model_table1(&plant);
    plant.g_m_s2 = 9.81;
    plant.payload_kg = mp_kg;
    TEST_ASSERT_EQUAL_INT(1, arm_model_ik(&plant, x0, q0));
    memset(&plant_state, 0, sizeof plant_state);
    plant_state.q[0] = drv[0].q_rad = q0[0];
    plant_state.q[1] = drv[1].q_rad = q0[1];
    use_plant = 1;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_ctrl_preset(NSM_PRESET_ENVELOPE, &cfg.ctrl));
    cfg.ctrl.enc_cpr = 1048576u; /* the fine encoder's gains (0, unknown, would get the coarse ones) */
    cfg.approach_us = 1000000u;
    cfg.hold_us = 200000u;
    reinit();
    run_until(NSM_APP_APPROACH, 1300);
    *fault_tick = 0u;
    for (unsigned i = 1; i <= 1200u; i++) {
        sim_tick();
        if (nsm_app_get_state(&app) == NSM_APP_FAULT) {
            *fault_tick = i;
            break;
        }
    }
    return nsm_app_get_state(&app);
}

static void test_app_refuses_to_move_an_arm_too_heavy_for_its_motors(void)
{
    /* 2 kg in a vertical plane: the paper's circle needs 46.6 N m of joint 1's 50 (gravity 56 N m x cos q1 plus the
     * dynamics; tools: the arm model), beyond 90 %: GRAVITY_LIMIT at the end of the 1 s settle, before any move */
    unsigned t;
    TEST_ASSERT_EQUAL_INT(NSM_APP_FAULT, settle_vertical(2.0, &t));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_GRAVITY_LIMIT, nsm_app_get_fault(&app));
    TEST_ASSERT_TRUE(t >= 1000u && t <= 1003u);
    TEST_ASSERT_EQUAL_STRING("GRAVITY_LIMIT", nsm_app_fault_name(NSM_FAULT_GRAVITY_LIMIT));
    /* without the payload (35.2 N m, 70 %) the approach goes on */
    setUp();
    TEST_ASSERT_EQUAL_INT(NSM_APP_APPROACH, settle_vertical(0.0, &t));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
    TEST_ASSERT_EQUAL_INT(1, app.gravity_checked);
}

/* ---------------------------------------------------------------- stale and missing feedback */

static void test_app_holds_previous_torque_for_one_missing_sample(void)
{
    to_tracking();
    run(5);
    double t1 = torque_sent(1), t2 = torque_sent(2);
    drv[0].enc_on = 0;
    sim_tick(); /* drive 1's sample is 1 tick old: the same torques again, no step */
    uint32_t steps = nsm_app_get_counters(&app)->ctrl_steps;
    TEST_ASSERT_EQUAL_DOUBLE(t1, torque_sent(1));
    TEST_ASSERT_EQUAL_DOUBLE(t2, torque_sent(2));
    TEST_ASSERT_EQUAL_UINT32(1, nsm_app_get_counters(&app)->torque_holds);
    drv[0].enc_on = 1;
    sim_tick();
    TEST_ASSERT_EQUAL_UINT32(steps + 1, nsm_app_get_counters(&app)->ctrl_steps);
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
}

static void test_app_sends_zero_torque_when_the_sample_is_two_ticks_old(void)
{
    to_tracking();
    run(5);
    drv[1].enc_on = 0;
    sim_tick();
    TEST_ASSERT_EQUAL_UINT32(1, nsm_app_get_counters(&app)->torque_holds);
    sim_tick();
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_UINT32(1, nsm_app_get_counters(&app)->torque_zeroed);
    drv[1].enc_on = 1;
    sim_tick();
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    TEST_ASSERT_TRUE(torque_sent(1) == tu_d(nsm_app_last_output(&app)->tau_Nm.v[0]));
}

static void test_app_feedback_timeout_sends_zero_torque_then_idle(void)
{
    to_tracking();
    run(5);
    drv[1].enc_on = 0;
    sim_tick(); /* age 1: hold */
    sim_tick(); /* age 2: zero */
    assert_zero_torque_both();
    sim_tick(); /* age 3 = timeout: still zero, not yet a fault */
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    assert_zero_torque_both();
    sim_tick(); /* age 4 > timeout: fault, zero torque on this very tick */
    assert_fault(NSM_FAULT_FEEDBACK_TIMEOUT);
    TEST_ASSERT_EQUAL_UINT8(2, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_UINT32(0xFFFFFFFFu, axis_state_sent(1));
    sim_tick(); /* next tick: IDLE to both, zero torque once more */
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(1));
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(2));
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_INT(1, fake_hal_fault_output_level());
    sim_tick();
    TEST_ASSERT_EQUAL_UINT(0, count_id(id_of(1, NSM_CMD_SET_INPUT_TORQUE)));
    TEST_ASSERT_EQUAL_UINT(0, count_id(id_of(1, NSM_CMD_ESTOP)));
    run(100);
    assert_fault(NSM_FAULT_FEEDBACK_TIMEOUT); /* latched */
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_idle);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_idle);
}

static void test_app_never_exceeds_the_tx_budget_and_always_sends_both_torques_when_controlled(void)
{
    unsigned ticks = 0;
    for (; ticks < 3000u; ticks++) {
        sim_tick();
        TEST_ASSERT_TRUE(tick_tx_n <= cfg.tx_frames_per_tick);
        nsm_app_state st = nsm_app_get_state(&app);
        if (st == NSM_APP_APPROACH || st == NSM_APP_HOLD || st == NSM_APP_TRACKING) {
            TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(1, NSM_CMD_SET_INPUT_TORQUE)));
            TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(2, NSM_CMD_SET_INPUT_TORQUE)));
        }
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    nsm_app_request_estop(&app); /* the fault sequence stays within the budget too */
    for (unsigned k = 0; k < 10u; k++) {
        sim_tick();
        TEST_ASSERT_TRUE(tick_tx_n <= cfg.tx_frames_per_tick);
    }
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_estop);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_estop);
}

static void test_app_a_repeated_sample_of_a_moving_drive_is_stale(void)
{
    to_tracking();
    /* drive 1 keeps sending the same position while its velocity says it moves */
    drv[0].qd_rad_s = 0.5;
    run(2); /* first frame with the new velocity is fresh; from the second on: replays */
    uint32_t replays0 = nsm_app_get_counters(&app)->rx_replayed;
    TU_ASSERT_ABOVE(replays0, 0.5);
    unsigned n = run_until(NSM_APP_FAULT, 20);
    TU_ASSERT_BELOW(n, cfg.feedback_timeout_ticks + 2u);
    assert_fault(NSM_FAULT_FEEDBACK_STALE);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

static void test_app_an_implausible_position_jump_is_a_bad_measurement(void)
{
    to_tracking();
    drv[1].q_rad += 0.005; /* 5 mrad in one tick while the velocity says 0 */
    sim_tick();
    assert_fault(NSM_FAULT_BAD_MEASUREMENT);
    TEST_ASSERT_EQUAL_UINT8(2, nsm_app_get_fault_axis(&app));
    TEST_ASSERT_EQUAL_UINT(1u, nsm_app_get_counters(&app)->rx_implausible);
    assert_zero_torque_both();
}

/* The encoder frame drive i sends this tick (its current q, qd). */
static nsm_can_frame encoder_frame(unsigned i)
{
    nsm_proto_encoder e;
    nsm_can_frame f;
    e.pos_rad = nsm_acc_from_double(drv[i].q_rad);
    e.vel_rad_s = tu_r(drv[i].qd_rad_s);
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_encode_encoder((uint8_t)(i + 1u), &e, &f));
    return f;
}

/* n ticks with drive 1 turning at qd (its position advances qd * 1 ms a tick). */
static void run_moving(unsigned n, double qd)
{
    for (unsigned k = 0; k < n; k++) {
        drv[0].qd_rad_s = qd;
        drv[0].q_rad += qd * 1e-3;
        sim_tick();
    }
}

static double drive1_pos_used(void) { return nsm_acc_to_double(nsm_app_get_drive(&app, 1u)->enc.pos_rad); }

static void test_app_the_approach_starts_at_the_arms_velocity(void)
{
    /* the arm coasts (e.g. after a fault, with the drives IDLE) while the board enables */
    const double qd1 = 0.3, qd2 = -0.2;
    drv[0].qd_rad_s = qd1;
    drv[1].qd_rad_s = qd2;
    unsigned k;
    for (k = 0; k < 100u && nsm_app_get_state(&app) != NSM_APP_APPROACH; k++) {
        drv[0].q_rad += qd1 * 1e-3;
        drv[1].q_rad += qd2 * 1e-3;
        sim_tick();
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_APPROACH, nsm_app_get_state(&app));
    double q1 = drv[0].q_rad, q12 = drv[0].q_rad + drv[1].q_rad; /* the sample the approach started from */
    drv[0].q_rad += qd1 * 1e-3;
    drv[1].q_rad += qd2 * 1e-3;
    sim_tick(); /* the first controller step of the approach (one tick into it) */
    const nsm_traj_sample *ref = nsm_app_last_reference(&app);
    double l1 = tu_d(cfg.ctrl.geom_nominal.l1_m), l2 = tu_d(cfg.ctrl.geom_nominal.l2_m);
    double vx = (-l1 * sin(q1) - l2 * sin(q12)) * qd1 - l2 * sin(q12) * qd2;
    double vy = (l1 * cos(q1) + l2 * cos(q12)) * qd1 + l2 * cos(q12) * qd2;
    /* 1 ms into a 20 ms move: g'(0.05) = 0.96 of the start velocity, plus the move's own s'(0.05) */
    TEST_ASSERT_DOUBLE_WITHIN(0.06 * fabs(vx) + 0.01, vx, tu_d(ref->xd_m_s.v[0]));
    TEST_ASSERT_DOUBLE_WITHIN(0.06 * fabs(vy) + 0.01, vy, tu_d(ref->xd_m_s.v[1]));
}

static void test_app_a_late_duplicate_after_the_fresh_sample_is_not_used(void)
{
    to_tracking();
    run_moving(5, 0.5);
    nsm_can_frame old = encoder_frame(0); /* the sample of the last tick */
    push_extra(&old);                     /* arrives again after the next tick's fresh one */
    uint32_t ooo0 = nsm_app_get_counters(&app)->rx_out_of_order;
    run_moving(1, 0.5);
    TEST_ASSERT_EQUAL_UINT(ooo0 + 1u, nsm_app_get_counters(&app)->rx_out_of_order);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, drv[0].q_rad, drive1_pos_used()); /* the old one: 5e-4 off */ /* the fresh sample is the one in use */
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    /* the same late frame with the drive at rest is harmless and not flagged */
    run_moving(3, 0.0);
    old = encoder_frame(0);
    push_extra(&old);
    run_moving(1, 0.0);
    TEST_ASSERT_EQUAL_UINT(ooo0 + 1u, nsm_app_get_counters(&app)->rx_out_of_order);
}

static void test_app_a_delayed_sample_before_the_fresh_one_is_used_in_order(void)
{
    to_tracking();
    run_moving(5, -0.5);
    drv[0].enc_on = 0;
    run_moving(1, -0.5); /* this tick's sample is late ... */
    nsm_can_frame late = encoder_frame(0);
    drv[0].enc_on = 1;
    push_extra(&late); /* ... and arrives after the next tick's one: older, but ahead of the one in use */
    uint32_t ooo0 = nsm_app_get_counters(&app)->rx_out_of_order;
    uint32_t steps0 = nsm_app_get_counters(&app)->ctrl_steps;
    run_moving(1, -0.5);
    /* both were newer than the sample in use; the newest (this tick's) is the one in use */
    TEST_ASSERT_EQUAL_UINT(ooo0 + 1u, nsm_app_get_counters(&app)->rx_out_of_order);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4, drv[0].q_rad, drive1_pos_used()); /* the old one: 5e-4 off */
    TEST_ASSERT_EQUAL_UINT(steps0 + 1u, nsm_app_get_counters(&app)->ctrl_steps);
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
}

static void test_app_only_older_samples_arriving_is_stale(void)
{
    to_tracking();
    run_moving(5, 0.5);
    nsm_can_frame prev = encoder_frame(0);
    run_moving(1, 0.5);
    drv[0].enc_on = 0;
    unsigned k;
    for (k = 0; k < 10u && nsm_app_get_state(&app) != NSM_APP_FAULT; k++) {
        push_extra(&prev); /* a sample one tick older than the one in use, again and again */
        run_moving(1, 0.5);
    }
    TU_ASSERT_BELOW(k, cfg.feedback_timeout_ticks + 2u);
    assert_fault(NSM_FAULT_FEEDBACK_STALE);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

static void test_app_true_samples_behind_a_corrupted_one_are_a_bad_measurement(void)
{
    to_tracking();
    run_moving(5, 0.5);
    /* one sample 1.5 mrad ahead of the truth: within max_jump_rad (2 mrad), so it is used ... */
    drv[0].q_rad += 1.5e-3;
    run_moving(1, 0.5);
    drv[0].q_rad -= 1.5e-3;
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    /* ... and the true samples after it fall behind it: the first is taken as a late frame, the
     * second (a different one) shows that the sample in use was wrong */
    run_moving(1, 0.5);
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    run_moving(1, 0.5);
    assert_fault(NSM_FAULT_BAD_MEASUREMENT);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

static void test_app_a_sample_far_behind_is_a_bad_measurement_not_a_late_one(void)
{
    to_tracking();
    run_moving(5, 0.5);
    nsm_can_frame f;
    double q = drv[0].q_rad;
    drv[0].q_rad = q - 0.01; /* 20 steps behind: older than any sample the timeout lets be late */
    f = encoder_frame(0);
    drv[0].q_rad = q;
    push_extra(&f);
    run_moving(1, 0.5);
    assert_fault(NSM_FAULT_BAD_MEASUREMENT);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
}

static void test_app_a_late_sample_beyond_the_joint_limit_is_a_joint_limit(void)
{
    cfg.q_max_rad[0] = tu_r(Q1 + 0.0005); /* joint 1 starts 0.5 mrad inside its upper limit ... */
    reinit();
    to_tracking();
    run_moving(5, -0.5); /* ... and turns away from it */
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    double q = drv[0].q_rad;
    drv[0].q_rad = tu_d(cfg.q_max_rad[0]) + 0.0001; /* a delayed sample from beyond the limit arrives late */
    nsm_can_frame f = encoder_frame(0);
    drv[0].q_rad = q;
    push_extra(&f);
    run_moving(1, -0.5);
    /* it is behind the sample in use (not used), but it shows the joint was beyond its limit */
    assert_fault(NSM_FAULT_JOINT_LIMIT);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

static void test_app_a_tracking_error_that_stays_large_is_a_tracking_error(void)
{
    /* the emulated drives do not move: the reference runs away from the arm */
    cfg.track_err_max_m = tu_r(0.05);
    cfg.track_err_ticks = 20u;
    reinit();
    double e = 0;
    unsigned n;
    for (n = 0; n < 5000u && nsm_app_get_state(&app) != NSM_APP_FAULT; n++) {
        const nsm_ctrl_out *o = nsm_app_last_output(&app);
        e = hypot(tu_d(o->dx_m.v[0]), tu_d(o->dx_m.v[1]));
        sim_tick();
    }
    assert_fault(NSM_FAULT_TRACKING_ERROR);
    TU_ASSERT_ABOVE(e, 0.05 * 0.98); /* the last step before the fault was above the limit */
    assert_zero_torque_both();
}

static void test_app_a_joint_faster_than_the_speed_limit_is_an_overspeed(void)
{
    cfg.max_dqd_rad_s = tu_r(100.0); /* only the speed limit (the drive's position does not follow) */
    cfg.max_jump_rad = tu_r(1.0);
    reinit();
    to_tracking();
    drv[1].qd_rad_s = 9.5;
    sim_tick();
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app)); /* fast, but allowed */
    drv[1].qd_rad_s = 10.5;
    sim_tick();
    assert_fault(NSM_FAULT_OVERSPEED);
    TEST_ASSERT_EQUAL_UINT8(2, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

static void test_app_an_implausible_speed_change_is_a_bad_measurement(void)
{
    to_tracking();
    run_moving(1, 0.9); /* 900 rad/s^2: within the default 1 rad/s per tick */
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app));
    run_moving(1, 0.9 - 1.1);
    assert_fault(NSM_FAULT_BAD_MEASUREMENT);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    TEST_ASSERT_EQUAL_UINT(1u, nsm_app_get_counters(&app)->rx_implausible);
    assert_zero_torque_both();
}

static void test_app_error_passive_is_tolerated_briefly_then_latches(void)
{
    to_tracking();
    nsm_can_health h = {130u, 0u, 0u, 1u};
    fake_hal_set_health(&h);
    run(cfg.error_passive_ticks);
    TEST_ASSERT_EQUAL_INT(NSM_APP_TRACKING, nsm_app_get_state(&app)); /* a burst: tolerated */
    sim_tick();
    assert_fault(NSM_FAULT_CAN_ERROR_PASSIVE);
    nsm_can_health ok = {0u, 0u, 0u, 0u};
    fake_hal_set_health(&ok);
}

static void test_app_heartbeat_timeout_faults(void)
{
    to_tracking();
    drv[0].hb_on = 0;
    unsigned last_hb = tick_no - 1u - (tick_no - 1u) % 10u; /* tick of drive 1's last heartbeat */
    unsigned n = run_until(NSM_APP_FAULT, 100);
    TEST_ASSERT_EQUAL_UINT(last_hb + cfg.heartbeat_timeout_ticks + 1u, tick_no - 1u);
    (void)n;
    assert_fault(NSM_FAULT_HEARTBEAT_TIMEOUT);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

/* ---------------------------------------------------------------- bad input */

/* Frame sorting (malformed, unknown, ignored) and the per-tick drain limit: tests/unity/test_link.c. */

static void test_app_refuses_a_nan_measurement(void)
{
    to_tracking();
    run(3);
    drv[0].nan_next = 1;
    sim_tick();
    assert_fault(NSM_FAULT_BAD_MEASUREMENT);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both(); /* and no torque computed from it */
    TEST_ASSERT_EQUAL_UINT32(1, nsm_app_get_counters(&app)->rx_bad_value);
}

static void test_app_nan_stream_never_counts_as_present(void)
{
    for (unsigned i = 0; i < 50; i++) {
        drv[0].nan_next = 1;
        sim_tick();
    }
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_UINT32(50, nsm_app_get_counters(&app)->rx_bad_value);
}

/* ---------------------------------------------------------------- drive faults */

static void test_app_drive_error_faults(void)
{
    to_tracking();
    drv[1].error = NSM_AXIS_ERROR_DRV_FAULT; /* reported in its next heartbeat */
    run_until(NSM_APP_FAULT, 11);
    TEST_ASSERT_EQUAL_UINT(5, (tick_no - 1u) % 10u); /* the tick drive 2's heartbeat arrived */
    assert_fault(NSM_FAULT_DRIVE_ERROR);
    TEST_ASSERT_EQUAL_UINT8(2, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
}

static void test_app_drive_leaving_closed_loop_faults(void)
{
    to_tracking();
    drv[0].state = NSM_AXIS_STATE_IDLE;
    run_until(NSM_APP_FAULT, 11);
    assert_fault(NSM_FAULT_DRIVE_LEFT_CLOSED_LOOP);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
}

/* ---------------------------------------------------------------- limits */

static void test_app_joint_limit_faults_before_any_torque(void)
{
    cfg.q_max_rad[1] = tu_r(1.0); /* q2 = 1.2 is beyond */
    reinit();
    run_until(NSM_APP_FAULT, 40);
    assert_fault(NSM_FAULT_JOINT_LIMIT);
    TEST_ASSERT_EQUAL_UINT8(2, nsm_app_get_fault_axis(&app));
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_DOUBLE(0.0, drv[0].tau_Nm);
    TEST_ASSERT_EQUAL_UINT32(0, nsm_app_get_counters(&app)->ctrl_steps);
}

static void test_app_workspace_limit_faults(void)
{
    cfg.r_max_m = tu_r(0.6); /* the arm is at r = 0.707 m */
    reinit();
    run_until(NSM_APP_FAULT, 40);
    assert_fault(NSM_FAULT_WORKSPACE_LIMIT);
    assert_zero_torque_both();
}

static void test_app_singular_configuration_faults(void)
{
    drv[1].q_rad = 0.0; /* stretched arm: det(Jh) = 0 */
    run_until(NSM_APP_FAULT, 40);
    assert_fault(NSM_FAULT_SINGULARITY);
    assert_zero_torque_both();
}

/* ---------------------------------------------------------------- system faults */

static void test_app_bus_off_faults(void)
{
    to_tracking();
    nsm_can_health h = {200, 10, 1, 1};
    fake_hal_set_health(&h);
    sim_tick();
    assert_fault(NSM_FAULT_CAN_BUS_OFF);
    assert_zero_torque_both();
}

static void test_app_a_send_refused_as_bus_off_latches_can_bus_off(void)
{
    to_tracking();
    fake_hal_set_tx_bus_off(1); /* the HAL says bus-off on the send; its health read still says fine */
    sim_tick();
    TEST_ASSERT_TRUE(nsm_app_get_counters(&app)->tx_bus_off >= 2u); /* both torque frames */
    sim_tick();
    assert_fault(NSM_FAULT_CAN_BUS_OFF);
    fake_hal_set_tx_bus_off(0);
    run(5);
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_IDLE, drv[0].state); /* IDLE went out once the bus was back */
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_IDLE, drv[1].state);
}

/* ---------------------------------------------------------------- safe state confirmed (nsm_safe) */

static void test_app_idle_is_resent_until_the_heartbeat_confirms_it(void)
{
    to_tracking();
    drv[0].ignore_idle = 1u; /* ignores the first IDLE */
    drv[0].watchdog_on = 0;  /* and has no command watchdog (ODrive's default): only IDLE stops it */
    nsm_app_report_overrun(&app);
    sim_tick();
    assert_fault(NSM_FAULT_TICK_OVERRUN);
    run(2);
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_idle);
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, drv[0].state);
    /* its next heartbeat (within 10 ms) still says closed loop: IDLE again in that tick + lag */
    run(10u + NSM_SAFE_HB_LAG_TICKS);
    TEST_ASSERT_EQUAL_UINT(2, drv[0].n_idle);
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_IDLE, drv[0].state);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_idle);
    run(200); /* both confirmed by their heartbeats: nothing more */
    TEST_ASSERT_EQUAL_UINT(2, drv[0].n_idle);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_idle);
    assert_fault(NSM_FAULT_TICK_OVERRUN);
}

static void test_app_estop_is_resent_with_idle_until_confirmed(void)
{
    to_tracking();
    drv[1].hb_on = 0; /* drive 2's heartbeats are lost: it never confirms */
    nsm_app_request_estop(&app);
    run(3);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_estop);
    run(NSM_SAFE_RETRY_TICKS);
    TEST_ASSERT_EQUAL_UINT(2, drv[1].n_idle);
    TEST_ASSERT_EQUAL_UINT(2, drv[1].n_estop);
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_estop); /* drive 1 confirmed IDLE */
    run(NSM_SAFE_RETRY_TICKS * (NSM_SAFE_TRIES_MAX + 5u));
    TEST_ASSERT_EQUAL_UINT(NSM_SAFE_TRIES_MAX, drv[1].n_idle); /* bounded */
    TEST_ASSERT_EQUAL_UINT(NSM_SAFE_TRIES_MAX, drv[1].n_estop);
    assert_fault(NSM_FAULT_ESTOP); /* silent, not refusing: the code stays */
}

static void test_app_a_drive_back_in_closed_loop_during_fault_gets_idle_again(void)
{
    to_tracking();
    nsm_app_report_overrun(&app);
    run(30);
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_IDLE, drv[1].state);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_idle);
    drv[1].state = NSM_AXIS_STATE_CLOSED_LOOP_CONTROL; /* another node (or a glitch) enables it */
    drv[1].watchdog_on = 0;
    run(12);
    TEST_ASSERT_EQUAL_UINT(2, drv[1].n_idle);
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_IDLE, drv[1].state);
    assert_fault(NSM_FAULT_TICK_OVERRUN);
}

static void test_app_a_drive_that_never_goes_idle_latches_safe_state_unconfirmed(void)
{
    nsm_proto_status st;
    to_tracking();
    drv[0].ignore_idle = 1000u;
    drv[0].watchdog_on = 0;
    nsm_app_report_overrun(&app);
    sim_tick();
    assert_fault(NSM_FAULT_TICK_OVERRUN);
    run(10u * (NSM_SAFE_TRIES_MAX + 2u));
    TEST_ASSERT_EQUAL_UINT(NSM_SAFE_TRIES_MAX, drv[0].n_idle);
    assert_fault(NSM_FAULT_SAFE_STATE_UNCONFIRMED);
    TEST_ASSERT_EQUAL_UINT8(1, nsm_app_get_fault_axis(&app));
    st = next_status();
    TEST_ASSERT_EQUAL_UINT8(NSM_FAULT_SAFE_STATE_UNCONFIRMED, st.fault_code);
    run(100);
    TEST_ASSERT_EQUAL_UINT(NSM_SAFE_TRIES_MAX, drv[0].n_idle); /* no more tries */
    TEST_ASSERT_EQUAL_STRING("SAFE_STATE_UNCONFIRMED", nsm_app_fault_name(NSM_FAULT_SAFE_STATE_UNCONFIRMED));
}

static void test_app_a_port_fault_latches_and_cannot_be_cleared(void)
{
    nsm_app_report_port_fault(&app, NSM_FAULT_HSE_NOT_READY); /* at boot, before the first tick */
    sim_tick();
    assert_fault(NSM_FAULT_HSE_NOT_READY);
    run(10);
    nsm_app_clear_faults(&app);
    run(50);
    assert_fault(NSM_FAULT_HSE_NOT_READY);
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_closed + drv[1].n_closed); /* never enabled */
    TEST_ASSERT_EQUAL_STRING("HSE_NOT_READY", nsm_app_fault_name(NSM_FAULT_HSE_NOT_READY));
}

static void test_app_reported_overruns_fault_and_are_counted(void)
{
    to_tracking();
    nsm_app_report_overrun(&app);
    nsm_app_report_overrun(&app);
    sim_tick();
    assert_fault(NSM_FAULT_TICK_OVERRUN);
    TEST_ASSERT_EQUAL_UINT32(2, nsm_app_get_counters(&app)->overruns);
    nsm_proto_status st = next_status();
    TEST_ASSERT_EQUAL_UINT32(2, st.tick_overruns);
    TEST_ASSERT_EQUAL_UINT8(NSM_FAULT_TICK_OVERRUN, st.fault_code);
}

static void test_app_estop_sends_zero_torque_idle_and_estop(void)
{
    to_tracking();
    run(3);
    nsm_app_request_estop(&app);
    sim_tick();
    assert_fault(NSM_FAULT_ESTOP);
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_UINT(0, count_id(id_of(1, NSM_CMD_ESTOP)));
    sim_tick();
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(1));
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(2));
    assert_zero_torque_both();
    sim_tick();
    TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(1, NSM_CMD_ESTOP)));
    TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(2, NSM_CMD_ESTOP)));
    TEST_ASSERT_EQUAL_UINT8(0, find_id(id_of(2, NSM_CMD_ESTOP))->dlc);
    run(20);
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_estop);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_estop);
    TEST_ASSERT_EQUAL_INT(1, fake_hal_fault_output_level());
    assert_fault(NSM_FAULT_ESTOP);
}

static void test_app_first_fault_stays_latched_but_estop_still_reaches_the_drives(void)
{
    to_tracking();
    nsm_app_report_overrun(&app);
    sim_tick();
    assert_fault(NSM_FAULT_TICK_OVERRUN);
    run(5);
    nsm_can_health h = {0, 0, 1, 0};
    fake_hal_set_health(&h);
    nsm_app_request_estop(&app);
    sim_tick();
    sim_tick();
    assert_fault(NSM_FAULT_TICK_OVERRUN);
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_estop);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_estop);
}

static void test_app_fault_drops_a_queued_enable_request(void)
{
    run_until(NSM_APP_ENABLING, 20);
    sim_tick(); /* controller mode out; closed loop queued for the next tick */
    nsm_app_request_estop(&app);
    run(30);
    assert_fault(NSM_FAULT_ESTOP);
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_closed + drv[1].n_closed);
    TEST_ASSERT_EQUAL_INT(NSM_AXIS_STATE_IDLE, drv[0].state);
}

static void test_app_clear_faults_returns_to_wait_drives_and_reenables(void)
{
    to_tracking();
    nsm_app_request_estop(&app);
    sim_tick();
    assert_fault(NSM_FAULT_ESTOP);
    nsm_app_clear_faults(&app); /* too early: honoured once the IDLE/Estop frames are out */
    sim_tick();
    assert_fault(NSM_FAULT_ESTOP);
    sim_tick(); /* Estop out on this tick */
    assert_fault(NSM_FAULT_ESTOP);
    sim_tick();
    TEST_ASSERT_EQUAL_INT(NSM_APP_WAIT_DRIVES, nsm_app_get_state(&app));
    TEST_ASSERT_EQUAL_INT(NSM_FAULT_NONE, nsm_app_get_fault(&app));
    TEST_ASSERT_EQUAL_INT(0, fake_hal_fault_output_level());
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_estop);
    sim_tick(); /* Clear_Errors to both */
    TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(1, NSM_CMD_CLEAR_ERRORS)));
    TEST_ASSERT_EQUAL_UINT(1, count_id(id_of(2, NSM_CMD_CLEAR_ERRORS)));
    TEST_ASSERT_EQUAL_HEX32(0, drv[0].error | drv[1].error);
    /* the recovery's approach starts with the joint-space return (at least the approach's 20 ticks, then a 200 ms
     * hold), then the approach's move (20 ticks) and the hold (10) */
    run_until(NSM_APP_APPROACH, 50);
    TEST_ASSERT_TRUE(app.return_ticks >= 20u + NSM_APP_RETURN_DWELL_MS && app.return_ticks <= 5200u);
    run_until(NSM_APP_TRACKING, (unsigned)app.return_ticks + 40u);
    TEST_ASSERT_EQUAL_UINT(2, drv[0].n_closed);
}

static void test_app_a_clear_from_before_the_estop_does_not_clear_it(void)
{
    to_tracking();
    nsm_app_request_estop(&app);
    nsm_app_clear_faults(&app); /* taken in the same tick as the estop: does not count */
    run(30);
    assert_fault(NSM_FAULT_ESTOP);
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_closed);
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_clear + drv[1].n_clear);
}

static void test_app_invalid_config_is_rejected_and_latched(void)
{
    nsm_app_config bad = cfg;
    bad.feedback_hold_ticks = bad.feedback_timeout_ticks;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_app_init(&app, &bad));
    assert_fault(NSM_FAULT_CONFIG_INVALID);
    sim_tick();
    assert_zero_torque_both();
    TEST_ASSERT_EQUAL_UINT32(NSM_AXIS_STATE_IDLE, axis_state_sent(1));
    nsm_app_clear_faults(&app);
    run(50);
    assert_fault(NSM_FAULT_CONFIG_INVALID);
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_closed);
    /* the controller's own check also rejects (each rule of nsm_app_config_check: test_app_config.c) */
    bad = cfg;
    bad.ctrl.geom_est.l1_m = 0;
    TEST_ASSERT_EQUAL_INT(NSM_ERR_CONFIG, nsm_app_init(&app, &bad));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_app_init(NULL, &cfg));
    TEST_ASSERT_EQUAL_INT(NSM_ERR_ARG, nsm_app_init(&app, NULL));
}

/* ---------------------------------------------------------------- status, telemetry, timing */

static void test_app_status_frame_reports_state_and_fault(void)
{
    nsm_proto_status st = next_status();
    TEST_ASSERT_EQUAL_UINT8(NSM_APP_WAIT_DRIVES, st.ctrl_state);
    TEST_ASSERT_EQUAL_UINT8(NSM_FAULT_NONE, st.fault_code);
    TEST_ASSERT_EQUAL_UINT8(cfg.ctrl.law, st.ctrl_law);
    to_tracking();
    st = next_status();
    TEST_ASSERT_EQUAL_UINT8(NSM_APP_TRACKING, st.ctrl_state);
    TEST_ASSERT_EQUAL_UINT8(3, st.drives_alive);
    TEST_ASSERT_EQUAL_UINT8(nsm_app_last_output(&app)->flags & 3u, st.torque_saturated);
    nsm_app_request_estop(&app);
    st = next_status();
    TEST_ASSERT_EQUAL_UINT8(NSM_APP_FAULT, st.ctrl_state);
    TEST_ASSERT_EQUAL_UINT8(NSM_FAULT_ESTOP, st.fault_code);
    drv[1].hb_on = 0;
    run(60);
    st = next_status();
    TEST_ASSERT_EQUAL_UINT8(1, st.drives_alive);
    nsm_can_health h = {17, 4, 0, 1};
    fake_hal_set_health(&h);
    st = next_status();
    TEST_ASSERT_EQUAL_UINT32(17, st.can_tx_errors);
    TEST_ASSERT_EQUAL_UINT32(4, st.can_rx_errors);
}

static void test_app_status_and_telemetry_every_10_ticks_never_together(void)
{
    to_tracking();
    unsigned n_status = 0, n_tel = 0;
    for (unsigned i = 0; i < 100; i++) {
        sim_tick();
        unsigned s = count_id(NSM_PROTO_BOARD_STATUS_ID), t = count_id(NSM_PROTO_BOARD_TELEMETRY_ID);
        TEST_ASSERT_TRUE(s + t <= 1u);
        n_status += s;
        n_tel += t;
    }
    TEST_ASSERT_EQUAL_UINT(10, n_status);
    TEST_ASSERT_EQUAL_UINT(10, n_tel);
}

static void test_app_bus_load_while_tracking_matches_the_budget(void)
{
    to_tracking();
    bits_from_board = bits_from_drives = 0;
    run(1000); /* one second */
    /* 2 x 1000 torque + 100 telemetry + 100 status, all DLC 8 (135 bits) */
    TEST_ASSERT_EQUAL_UINT32(297000ul, bits_from_board);
    /* 2 x 1000 encoder estimates + 2 x 100 heartbeats (135 bits) */
    TEST_ASSERT_EQUAL_UINT32(297000ul, bits_from_drives);
    TEST_ASSERT_TRUE(bits_from_board + bits_from_drives <= 600000ul); /* <= 60 % of 1 Mbit/s */
}

static void test_app_telemetry_carries_sx_and_delta_x(void)
{
    to_tracking();
    const nsm_can_frame *f = NULL;
    for (unsigned i = 0; i < 11 && f == NULL; i++) {
        sim_tick();
        f = find_id(NSM_PROTO_BOARD_TELEMETRY_ID);
    }
    TEST_ASSERT_NOT_NULL(f);
    nsm_proto_telemetry tm;
    TEST_ASSERT_EQUAL_INT(NSM_OK, nsm_proto_decode_telemetry(f, &tm));
    const nsm_ctrl_out *o = nsm_app_last_output(&app);
    for (unsigned k = 0; k < 2; k++) {
        double sx = fmax(-3.2768, fmin(3.2767, tu_d(o->sx_m_s.v[k])));
        double dx = fmax(-0.32768, fmin(0.32767, tu_d(o->dx_m.v[k])));
        TEST_ASSERT_DOUBLE_WITHIN(1e-4, sx, tu_d(tm.sx_m_s[k]));
        TEST_ASSERT_DOUBLE_WITHIN(3e-5, dx, tu_d(tm.err_m[k]));
    }
    TEST_ASSERT_TRUE(fabs(tu_d(o->dx_m.v[0])) + fabs(tu_d(o->dx_m.v[1])) > 1e-3); /* not vacuous */
}

static void test_app_refreshes_the_watchdog_once_per_tick_in_every_state(void)
{
    run(50);
    TEST_ASSERT_EQUAL_UINT(50, fake_hal_watchdog_count());
    nsm_app_request_estop(&app);
    run(50);
    TEST_ASSERT_EQUAL_UINT(100, fake_hal_watchdog_count());
    TEST_ASSERT_EQUAL_UINT(100, fake_hal_fault_output_calls());
}

static void test_app_measures_tick_time_and_reports_the_maximum(void)
{
    fake_hal_set_time_autostep_us(37);
    run(15);
    TEST_ASSERT_EQUAL_UINT32(37, nsm_app_get_counters(&app)->tick_time_max_us);
    fake_hal_set_time_autostep_us(5);
    nsm_proto_status st = next_status();
    TEST_ASSERT_EQUAL_UINT32(5, nsm_app_get_counters(&app)->tick_time_last_us);
    TEST_ASSERT_EQUAL_UINT32(37000u, st.tick_time_max_ns);
}

static void test_app_retries_command_frames_the_hal_refused(void)
{
    run_until(NSM_APP_ENABLING, 20);
    fake_hal_set_tx_room(0);
    run(5);
    TEST_ASSERT_EQUAL_UINT(0, drv[0].n_mode);
    TEST_ASSERT_TRUE(nsm_app_get_counters(&app)->tx_failed > 0);
    fake_hal_set_tx_room(-1);
    run_until(NSM_APP_APPROACH, 40);
    TEST_ASSERT_EQUAL_UINT(1, drv[0].n_mode);
    TEST_ASSERT_EQUAL_UINT(1, drv[1].n_closed);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_app_boot_then_wait_drives_sends_no_drive_commands);
    RUN_TEST(test_app_enables_only_after_both_heartbeats);
    RUN_TEST(test_app_waits_for_both_encoder_streams);
    RUN_TEST(test_app_does_not_enable_a_drive_reporting_an_error);
    RUN_TEST(test_app_enable_timeout_faults_and_idles);
    RUN_TEST(test_app_enabling_feeds_the_drive_watchdog_every_tick);
    RUN_TEST(test_app_runs_approach_hold_tracking_with_one_step_per_tick);
    RUN_TEST(test_app_approach_ends_at_the_path_start_plus_offset);
    RUN_TEST(test_app_a_hold_at_its_torque_limit_latches_torque_saturation);
    RUN_TEST(test_app_the_hold_after_the_path_latches_torque_saturation);
    RUN_TEST(test_app_gives_the_controller_its_drives_velocity_bandwidth);
    RUN_TEST(test_app_stops_after_the_laps_and_holds_the_end_point);
    RUN_TEST(test_app_a_loop_held_at_its_torque_limit_latches_torque_saturation);
    RUN_TEST(test_app_each_step_uses_the_reference_of_its_own_time);
    RUN_TEST(test_app_tracks_the_circle_on_the_arm_model);
    RUN_TEST(test_app_refuses_to_move_an_arm_too_heavy_for_its_motors);
    RUN_TEST(test_app_holds_previous_torque_for_one_missing_sample);
    RUN_TEST(test_app_sends_zero_torque_when_the_sample_is_two_ticks_old);
    RUN_TEST(test_app_feedback_timeout_sends_zero_torque_then_idle);
    RUN_TEST(test_app_never_exceeds_the_tx_budget_and_always_sends_both_torques_when_controlled);
    RUN_TEST(test_app_a_repeated_sample_of_a_moving_drive_is_stale);
    RUN_TEST(test_app_an_implausible_position_jump_is_a_bad_measurement);
    RUN_TEST(test_app_the_approach_starts_at_the_arms_velocity);
    RUN_TEST(test_app_a_late_duplicate_after_the_fresh_sample_is_not_used);
    RUN_TEST(test_app_a_delayed_sample_before_the_fresh_one_is_used_in_order);
    RUN_TEST(test_app_only_older_samples_arriving_is_stale);
    RUN_TEST(test_app_true_samples_behind_a_corrupted_one_are_a_bad_measurement);
    RUN_TEST(test_app_a_sample_far_behind_is_a_bad_measurement_not_a_late_one);
    RUN_TEST(test_app_a_late_sample_beyond_the_joint_limit_is_a_joint_limit);
    RUN_TEST(test_app_a_tracking_error_that_stays_large_is_a_tracking_error);
    RUN_TEST(test_app_a_joint_faster_than_the_speed_limit_is_an_overspeed);
    RUN_TEST(test_app_an_implausible_speed_change_is_a_bad_measurement);
    RUN_TEST(test_app_error_passive_is_tolerated_briefly_then_latches);
    RUN_TEST(test_app_heartbeat_timeout_faults);
    RUN_TEST(test_app_refuses_a_nan_measurement);
    RUN_TEST(test_app_nan_stream_never_counts_as_present);
    RUN_TEST(test_app_drive_error_faults);
    RUN_TEST(test_app_drive_leaving_closed_loop_faults);
    RUN_TEST(test_app_joint_limit_faults_before_any_torque);
    RUN_TEST(test_app_workspace_limit_faults);
    RUN_TEST(test_app_singular_configuration_faults);
    RUN_TEST(test_app_bus_off_faults);
    RUN_TEST(test_app_a_send_refused_as_bus_off_latches_can_bus_off);
    RUN_TEST(test_app_idle_is_resent_until_the_heartbeat_confirms_it);
    RUN_TEST(test_app_estop_is_resent_with_idle_until_confirmed);
    RUN_TEST(test_app_a_drive_back_in_closed_loop_during_fault_gets_idle_again);
    RUN_TEST(test_app_a_drive_that_never_goes_idle_latches_safe_state_unconfirmed);
    RUN_TEST(test_app_a_port_fault_latches_and_cannot_be_cleared);
    RUN_TEST(test_app_reported_overruns_fault_and_are_counted);
    RUN_TEST(test_app_estop_sends_zero_torque_idle_and_estop);
    RUN_TEST(test_app_first_fault_stays_latched_but_estop_still_reaches_the_drives);
    RUN_TEST(test_app_fault_drops_a_queued_enable_request);
    RUN_TEST(test_app_clear_faults_returns_to_wait_drives_and_reenables);
    RUN_TEST(test_app_a_clear_from_before_the_estop_does_not_clear_it);
    RUN_TEST(test_app_invalid_config_is_rejected_and_latched);
    RUN_TEST(test_app_status_frame_reports_state_and_fault);
    RUN_TEST(test_app_status_and_telemetry_every_10_ticks_never_together);
    RUN_TEST(test_app_bus_load_while_tracking_matches_the_budget);
    RUN_TEST(test_app_telemetry_carries_sx_and_delta_x);
    RUN_TEST(test_app_refreshes_the_watchdog_once_per_tick_in_every_state);
    RUN_TEST(test_app_measures_tick_time_and_reports_the_maximum);
    RUN_TEST(test_app_retries_command_frames_the_hal_refused);
    return UNITY_END();
}
