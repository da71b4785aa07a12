/* The board's transmit side: per-tick budget and pending command frames (see nsm_tx.h). */
#include "nsm_tx.h"

void nsm_tx_send_torque(nsm_tx *t, nsm_app_counters *cnt, const nsm_vec2 *tau_Nm)
{
    nsm_can_frame f;
    uint8_t ax;
    for (ax = 1u; ax <= 2u; ax++) {
        if (nsm_proto_encode_torque(ax, tau_Nm->v[ax - 1u], &f) == NSM_OK) (void)nsm_tx_send(t, cnt, &f);
    }
}

int nsm_tx_command_frame(uint32_t bit, nsm_can_frame *f)
{
    switch (bit) {
    case NSM_TX_IDLE1: return nsm_proto_encode_set_axis_state(1u, NSM_AXIS_STATE_IDLE, f);
    case NSM_TX_IDLE2: return nsm_proto_encode_set_axis_state(2u, NSM_AXIS_STATE_IDLE, f);
    case NSM_TX_ESTOP1: return nsm_proto_encode_estop(1u, f);
    case NSM_TX_ESTOP2: return nsm_proto_encode_estop(2u, f);
    case NSM_TX_CLEAR1: return nsm_proto_encode_clear_errors(1u, 0u, f);
    case NSM_TX_CLEAR2: return nsm_proto_encode_clear_errors(2u, 0u, f);
    case NSM_TX_MODE1:
        return nsm_proto_encode_controller_mode(1u, NSM_CONTROL_MODE_TORQUE, NSM_INPUT_MODE_PASSTHROUGH, f);
    case NSM_TX_MODE2:
        return nsm_proto_encode_controller_mode(2u, NSM_CONTROL_MODE_TORQUE, NSM_INPUT_MODE_PASSTHROUGH, f);
    case NSM_TX_CLOSED1: return nsm_proto_encode_set_axis_state(1u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, f);
    case NSM_TX_CLOSED2: return nsm_proto_encode_set_axis_state(2u, NSM_AXIS_STATE_CLOSED_LOOP_CONTROL, f);
    default: return NSM_ERR_ARG;
    }
}

uint32_t nsm_tx_flush(nsm_tx *t, nsm_app_counters *cnt, uint32_t carried)
{
    uint32_t done = 0u;
    unsigned sent = 0u;
    unsigned b;
    if ((t->pending & carried) == 0u) return 0u; /* nothing queued: most ticks (the loop would test every bit) */
    for (b = 0; b < NSM_TX_CMD_COUNT && sent < NSM_TX_CMD_FRAMES_PER_TICK; b++) {
        uint32_t bit = 1u << b;
        nsm_can_frame f;
        if ((t->pending & carried & bit) == 0u) continue;
        if (nsm_tx_command_frame(bit, &f) != NSM_OK) {
            t->pending &= ~bit;
            continue;
        }
        if (nsm_tx_send(t, cnt, &f) != 0) break;
        t->pending &= ~bit;
        done |= bit;
        sent++;
    }
    return done;
}
