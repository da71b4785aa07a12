/**
 * @file repro_app.c
 * Minimal reproducers of the findings of the drive-link fuzzer (fuzz_app.c)
 * in firmware/core/nsm_app.c, over the fuzz HAL (all fixed in 20fb013; now
 * regression checks). Each scenario prints "ok" or "FINDING" and the
 * expected behaviour; the exit status is 1 if any finding is present.
 * Built and run by `make fuzz-repro` (both variants, ASan/UBSan). See
 * docs/quality.md, "Findings".
 */
#include <stdio.h>
#include <string.h>

#include "fuzz_hal.h"
#include "nsm_app.h"
#include "nsm_proto.h"

static nsm_app app;
static nsm_app_config cfg;
static int findings;

static void report(const char *name, int bug, const char *what)
{
    printf("  %-4s %-8s expected: %s\n", name, bug ? "FINDING" : "ok", what);
    if (bug) findings++;
}

static void push_heartbeat(uint8_t axis, uint32_t error, uint8_t state)
{
    nsm_proto_heartbeat hb = {error, state, 0u, 0u};
    nsm_can_frame f;
    (void)nsm_proto_encode_heartbeat(axis, &hb, &f);
    (void)fuzz_hal_push_rx(&f);
}

static void push_encoder(uint8_t axis, double q_rad)
{
    nsm_proto_encoder e;
    nsm_can_frame f;
    e.pos_rad = nsm_acc_from_double(q_rad);
    e.vel_rad_s = 0;
    (void)nsm_proto_encode_encoder(axis, &e, &f);
    (void)fuzz_hal_push_rx(&f);
}

/* Both drives healthy and IDLE: heartbeat and encoder sample from each. */
static void push_healthy(void)
{
    push_heartbeat(1u, 0u, NSM_AXIS_STATE_IDLE);
    push_heartbeat(2u, 0u, NSM_AXIS_STATE_IDLE);
    push_encoder(1u, 0.3);
    push_encoder(2u, 1.2);
}

/* Both drives in closed loop, fresh samples at (q1, q2). */
static void push_closed_loop(double q1, double q2)
{
    push_heartbeat(1u, 0u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL);
    push_heartbeat(2u, 0u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL);
    push_encoder(1u, q1);
    push_encoder(2u, q2);
}

static void tick(void)
{
    fuzz_hal_tx_clear();
    nsm_app_tick(&app);
}

static double torque_sent(uint8_t axis)
{
    size_t i;
    for (i = 0; i < fuzz_hal.tx_count; i++) {
        uint8_t ax;
        nsm_real tau;
        if (nsm_proto_decode_torque(&fuzz_hal.tx[i], &ax, &tau) == NSM_OK && ax == axis) return (double)nsm_to_float(tau);
    }
    return 0.0;
}

static unsigned sent(uint8_t axis, uint8_t cmd)
{
    unsigned n = 0u;
    size_t i;
    for (i = 0; i < fuzz_hal.tx_count; i++) {
        if (fuzz_hal.tx[i].id == nsm_proto_id(axis, cmd)) n++;
    }
    return n;
}

static void start(void)
{
    fuzz_hal_reset();
    nsm_app_default_config(&cfg);
    (void)nsm_app_init(&app, &cfg);
    tick(); /* BOOT -> WAIT_DRIVES */
}

/* K1: a clear taken in the same tick as an estop (or overrun / bus-off) is kept and clears that fault
 * once the IDLE/Estop frames are out; FAULT -> WAIT_DRIVES with Clear_Errors to the drives, and the
 * board re-enables with no clear after the estop. */
static void k1_stale_clear_undoes_estop(void)
{
    unsigned i;
    start();
    nsm_app_request_estop(&app);
    nsm_app_clear_faults(&app); /* e.g. an operator's clear racing the estop button */
    tick();
    for (i = 0; i < 10u; i++) tick();
    report("K1", nsm_app_get_state(&app) != NSM_APP_FAULT || nsm_app_get_fault(&app) != NSM_FAULT_ESTOP,
           "estop + clear in one tick: still FAULT/ESTOP 10 ticks later");
}

/* K2: in ENABLING the queued commands go out before the drives are supervised: a tick whose
 * heartbeat reports a drive error sends Set_Axis_State(CLOSED_LOOP) to the other drive and then
 * latches DRIVE_ERROR. */
static void k2_closed_loop_request_in_the_fault_tick(void)
{
    unsigned closed;
    start();
    push_healthy();
    tick(); /* -> ENABLING, enable frames queued */
    push_healthy();
    tick(); /* Set_Controller_Mode to both */
    push_heartbeat(1u, NSM_AXIS_ERROR_WATCHDOG_TIMER_EXPIRED, NSM_AXIS_STATE_IDLE);
    push_heartbeat(2u, 0u, NSM_AXIS_STATE_IDLE);
    push_encoder(1u, 0.3);
    push_encoder(2u, 1.2);
    tick(); /* drive 1 reports an error */
    closed = sent(1u, NSM_CMD_SET_AXIS_STATE) + sent(2u, NSM_CMD_SET_AXIS_STATE);
    report("K2", nsm_app_get_state(&app) == NSM_APP_FAULT && closed > 0u,
           "no Set_Axis_State(CLOSED_LOOP) in the tick that latches DRIVE_ERROR");
}

/* K3: after a clear, WAIT_DRIVES -> ENABLING happens in the very tick the Clear_Errors frames are
 * sent, on heartbeats the drives sent before receiving them (docs/protocol.md: "enables again only
 * after heartbeats sent after the Clear_Errors"). */
static void k3_enable_on_heartbeats_older_than_clear_errors(void)
{
    unsigned i;
    unsigned clears;
    start();
    nsm_app_request_estop(&app);
    for (i = 0; i < 5u; i++) {
        push_healthy();
        tick();
    }
    nsm_app_clear_faults(&app);
    push_healthy();
    tick(); /* FAULT -> WAIT_DRIVES, Clear_Errors queued */
    push_healthy();
    tick(); /* Clear_Errors out */
    clears = sent(1u, NSM_CMD_CLEAR_ERRORS) + sent(2u, NSM_CMD_CLEAR_ERRORS);
    report("K3", clears > 0u && nsm_app_get_state(&app) == NSM_APP_ENABLING,
           "not ENABLING in the tick the Clear_Errors frames go out");
}

/* K4: an invalid configuration keeps its tx_frames_per_tick; with 0 the CONFIG_INVALID fault
 * reaction (zero torque, IDLE) never reaches the drives. */
static void k4_config_invalid_with_no_tx_budget_sends_nothing(void)
{
    unsigned i;
    unsigned frames = 0u;
    fuzz_hal_reset();
    nsm_app_default_config(&cfg);
    cfg.tx_frames_per_tick = 0u;
    (void)nsm_app_init(&app, &cfg);
    for (i = 0; i < 5u; i++) {
        tick();
        frames += (unsigned)fuzz_hal.tx_count;
    }
    report("K4", frames == 0u, "CONFIG_INVALID still sends zero torque and IDLE to both drives");
}

/* K5: a torque limit above the codec's range (NSM_PROTO_TORQUE_MAX_NM) is accepted by nsm_app_init;
 * any torque above 1000 N*m then latches NONFINITE_OUTPUT at run time instead of CONFIG_INVALID. */
static void k5_torque_limit_above_the_wire_range_is_accepted(void)
{
    nsm_app_default_config(&cfg);
    cfg.ctrl.tau_max_Nm[0] = nsm_from_int(2000);
    report("K5", nsm_app_init(&app, &cfg) == NSM_OK, "tau_max_Nm = 2000 (> 1000 on the wire) rejected at init");
}

/* K6 (observation): on a hold tick (one drive's sample one tick late) the previous torque is sent
 * again without checking the other drive's new sample against the joint limits; JOINT_LIMIT latches
 * on the next tick with both samples. */
static void k6_hold_tick_ignores_a_new_out_of_limit_sample(void)
{
    unsigned i;
    double tau;
    start();
    for (i = 0; i < 20u && nsm_app_get_state(&app) != NSM_APP_TRACKING; i++) {
        push_closed_loop(0.3, 1.2);
        tick();
    }
    push_heartbeat(1u, 0u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL);
    push_encoder(1u, 3.5); /* beyond q_max_rad[0] = 3.1; drive 2's sample is late */
    tick();
    tau = torque_sent(1u) + torque_sent(2u);
    report("K6", nsm_app_get_state(&app) != NSM_APP_FAULT && tau != 0.0,
           "no non-zero torque after a sample beyond the joint limit (JOINT_LIMIT first)");
}

int main(void)
{
    printf("repro_app (%s):\n", NSM_VARIANT_NAME);
    k1_stale_clear_undoes_estop();
    k2_closed_loop_request_in_the_fault_tick();
    k3_enable_on_heartbeats_older_than_clear_errors();
    k4_config_invalid_with_no_tx_budget_sends_nothing();
    k5_torque_limit_above_the_wire_range_is_accepted();
    k6_hold_tick_ignores_a_new_out_of_limit_sample();
    printf("repro_app (%s): %d finding(s) present\n", NSM_VARIANT_NAME, findings);
    return findings ? 1 : 0;
}
