/**
 * @file nsm_proto.c
 * CAN codec of firmware/protocol/nsmc_arm.dbc. Integer-only in the fixed build.
 * Layout facts (start bits, lengths, factors) are checked against the DBC by
 * the golden vectors (tests/vectors/can_golden.json, tests/unity/test_proto.c).
 */
#include "nsm_proto.h"

#include <stddef.h>

/* |x| of an IEEE-754 binary32 bit pattern compares like an unsigned integer
 * (NaN and Inf sort above every finite value), so the range checks on wire
 * floats are integer compares in both builds. */
#define F32_ABS_MASK 0x7FFFFFFFu
#define F32_BITS_1000 0x447A0000u    /* 1000.0f */
#define F32_BITS_5000 0x459C4000u    /* 5000.0f */
#define F32_BITS_1000000 0x49742400u /* 1000000.0f */

#if NSM_PROTO_POS_MAX_TURNS == 5000
#define POS_MAX_BITS F32_BITS_5000
#elif NSM_PROTO_POS_MAX_TURNS == 1000000
#define POS_MAX_BITS F32_BITS_1000000
#else
#error "NSM_PROTO_POS_MAX_TURNS needs its binary32 bit pattern here"
#endif
#if NSM_PROTO_VEL_MAX_TURNS_S != 1000 || NSM_PROTO_TORQUE_MAX_NM != 1000
#error "velocity/torque limit changed: update the bit patterns"
#endif
#define VEL_MAX_BITS F32_BITS_1000
#define TORQUE_MAX_BITS F32_BITS_1000

#define TWO_PI NSM_R(6.283185307179586)

_Static_assert(NSM_PROTO_AXES == 2u, "ids below assume two drives");
_Static_assert(((1u << NSM_PROTO_CMD_BITS) | NSM_CMD_HEARTBEAT) == 0x21u, "CAN Simple id layout");
_Static_assert(NSM_PROTO_BOARD_STATUS_ID == ((16u << NSM_PROTO_CMD_BITS) | NSM_BOARD_CMD_STATUS), "board id");
_Static_assert(NSM_PROTO_BOARD_TELEMETRY_ID == ((16u << NSM_PROTO_CMD_BITS) | NSM_BOARD_CMD_TELEMETRY), "board id");

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)((unsigned)p[0] | ((unsigned)p[1] << 8)); }

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* Two's complement reinterpretation without implementation-defined conversion. */
static int32_t s16_from_u16(uint16_t u) { return u >= 0x8000u ? (int32_t)u - 0x10000 : (int32_t)u; }

static uint16_t u16_from_s16(int32_t s) { return (uint16_t)(s < 0 ? s + 0x10000 : s); }

static uint8_t sat_u8(uint32_t v) { return v > 0xFFu ? (uint8_t)0xFFu : (uint8_t)v; }

static uint8_t sat_bits(uint32_t v, uint32_t max) { return (uint8_t)(v > max ? max : v); }

static int valid_axis(uint8_t axis) { return axis >= 1u && axis <= NSM_PROTO_AXES; }

static int known_drive_cmd(uint32_t cmd)
{
    switch (cmd) {
    case NSM_CMD_HEARTBEAT:
    case NSM_CMD_ESTOP:
    case NSM_CMD_SET_AXIS_STATE:
    case NSM_CMD_GET_ENCODER_ESTIMATES:
    case NSM_CMD_SET_CONTROLLER_MODE:
    case NSM_CMD_SET_INPUT_TORQUE:
    case NSM_CMD_CLEAR_ERRORS:
        return 1;
    default:
        return 0;
    }
}

uint32_t nsm_proto_id(uint8_t axis, uint8_t cmd)
{
    if (!valid_axis(axis) || !known_drive_cmd(cmd)) return 0u;
    return ((uint32_t)axis << NSM_PROTO_CMD_BITS) | (uint32_t)cmd;
}

int nsm_proto_classify(uint32_t id, nsm_proto_addr *addr)
{
    uint32_t node;
    uint32_t cmd;
    if (addr == NULL) return NSM_ERR_ARG;
    /* the drives' frames first (every tick's encoder samples): node 1 or 2, never the board's node 16 */
    if (id <= 0x7FFu && (id >> NSM_PROTO_CMD_BITS) - 1u < NSM_PROTO_AXES) {
        cmd = id & NSM_PROTO_CMD_MASK;
        if (!known_drive_cmd(cmd)) return NSM_ERR_UNKNOWN_ID;
        addr->axis = (uint8_t)(id >> NSM_PROTO_CMD_BITS);
        addr->cmd = (uint8_t)cmd;
        return NSM_OK;
    }
    if (id == NSM_PROTO_BOARD_STATUS_ID || id == NSM_PROTO_BOARD_TELEMETRY_ID || id == NSM_PROTO_BOARD_REQUEST_ID ||
        id == NSM_PROTO_BOARD_REPLY_ID || id == NSM_PROTO_BOARD_VERSION_ID) {
        addr->axis = (uint8_t)NSM_PROTO_AXIS_BOARD;
        addr->cmd = (uint8_t)(id & NSM_PROTO_CMD_MASK);
        return NSM_OK;
    }
    if (id > 0x7FFu) return NSM_ERR_UNKNOWN_ID;
    node = id >> NSM_PROTO_CMD_BITS;
    cmd = id & NSM_PROTO_CMD_MASK;
    if (node < 1u || node > NSM_PROTO_AXES || !known_drive_cmd(cmd)) return NSM_ERR_UNKNOWN_ID;
    addr->axis = (uint8_t)node;
    addr->cmd = (uint8_t)cmd;
    return NSM_OK;
}

int nsm_proto_expected_dlc(const nsm_proto_addr *addr)
{
    if (addr == NULL) return -1;
    if (addr->axis == NSM_PROTO_AXIS_BOARD) {
        if (addr->cmd == NSM_BOARD_CMD_STATUS) return (int)NSM_PROTO_DLC_BOARD_STATUS;
        if (addr->cmd == NSM_BOARD_CMD_TELEMETRY) return (int)NSM_PROTO_DLC_BOARD_TELEMETRY;
        if (addr->cmd == NSM_BOARD_CMD_REQUEST) return (int)NSM_PROTO_DLC_BOARD_REQUEST;
        if (addr->cmd == NSM_BOARD_CMD_REPLY) return (int)NSM_PROTO_DLC_BOARD_REPLY;
        if (addr->cmd == NSM_BOARD_CMD_VERSION) return (int)NSM_PROTO_DLC_BOARD_VERSION;
        return -1;
    }
    if (!valid_axis(addr->axis)) return -1;
    switch (addr->cmd) {
    case NSM_CMD_HEARTBEAT: return (int)NSM_PROTO_DLC_HEARTBEAT;
    case NSM_CMD_ESTOP: return (int)NSM_PROTO_DLC_ESTOP;
    case NSM_CMD_SET_AXIS_STATE: return (int)NSM_PROTO_DLC_SET_AXIS_STATE;
    case NSM_CMD_GET_ENCODER_ESTIMATES: return (int)NSM_PROTO_DLC_ENCODER_ESTIMATES;
    case NSM_CMD_SET_CONTROLLER_MODE: return (int)NSM_PROTO_DLC_SET_CONTROLLER_MODE;
    case NSM_CMD_SET_INPUT_TORQUE: return (int)NSM_PROTO_DLC_SET_INPUT_TORQUE;
    case NSM_CMD_CLEAR_ERRORS: return (int)NSM_PROTO_DLC_CLEAR_ERRORS;
    default: return -1;
    }
}

/* Id and DLC check shared by the drive-message decoders. */
static int check_drive_frame(const nsm_can_frame *f, uint8_t cmd, uint8_t dlc, uint8_t *axis)
{
    nsm_proto_addr a;
    if (f == NULL) return NSM_ERR_ARG;
    if (nsm_proto_classify(f->id, &a) != NSM_OK || a.axis == NSM_PROTO_AXIS_BOARD || a.cmd != cmd)
        return NSM_ERR_FRAME;
    if (f->dlc != dlc) return NSM_ERR_FRAME;
    *axis = a.axis;
    return NSM_OK;
}

static void frame_start(nsm_can_frame *f, uint32_t id, uint8_t dlc)
{
    unsigned i;
    f->id = id;
    f->dlc = dlc;
    for (i = 0; i < 8u; i++) f->data[i] = 0u;
}

/* ---- heartbeat ---- */

int nsm_proto_decode_heartbeat(const nsm_can_frame *f, uint8_t *axis, nsm_proto_heartbeat *hb)
{
    uint8_t ax;
    int rc;
    if (axis == NULL || hb == NULL) return NSM_ERR_ARG;
    rc = check_drive_frame(f, NSM_CMD_HEARTBEAT, NSM_PROTO_DLC_HEARTBEAT, &ax);
    if (rc != NSM_OK) return rc;
    nsm_proto_decode_heartbeat_payload(f, hb);
    *axis = ax;
    return NSM_OK;
}

void nsm_proto_decode_heartbeat_payload(const nsm_can_frame *f, nsm_proto_heartbeat *hb)
{
    hb->axis_error = get_u32(&f->data[0]);
    hb->axis_state = f->data[4];
    hb->procedure_result = f->data[5];
    hb->trajectory_done = (uint8_t)(f->data[6] & 1u);
}

int nsm_proto_encode_heartbeat(uint8_t axis, const nsm_proto_heartbeat *hb, nsm_can_frame *f)
{
    if (!valid_axis(axis) || hb == NULL || f == NULL) return NSM_ERR_ARG;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_HEARTBEAT), NSM_PROTO_DLC_HEARTBEAT);
    put_u32(&f->data[0], hb->axis_error);
    f->data[4] = hb->axis_state;
    f->data[5] = hb->procedure_result;
    f->data[6] = hb->trajectory_done != 0u ? 1u : 0u;
    return NSM_OK;
}

/* ---- encoder estimates ---- */

static int f32_within(uint32_t bits, uint32_t max_bits) { return (bits & F32_ABS_MASK) <= max_bits; }

int nsm_proto_decode_encoder(const nsm_can_frame *f, uint8_t *axis, nsm_proto_encoder *enc)
{
    uint8_t ax;
    int rc;
    if (axis == NULL || enc == NULL) return NSM_ERR_ARG;
    rc = check_drive_frame(f, NSM_CMD_GET_ENCODER_ESTIMATES, NSM_PROTO_DLC_ENCODER_ESTIMATES, &ax);
    if (rc != NSM_OK) return rc;
    rc = nsm_proto_decode_encoder_payload(f, enc);
    if (rc != NSM_OK) return rc;
    *axis = ax;
    return NSM_OK;
}

int nsm_proto_decode_encoder_payload(const nsm_can_frame *f, nsm_proto_encoder *enc)
{
    uint32_t pb;
    uint32_t vb;
    int ok = 1; /* the converters only ever clear it */
    nsm_acc pos_turns;
    nsm_real vel_turns_s;
    pb = get_u32(&f->data[0]);
    vb = get_u32(&f->data[4]);
    if (!f32_within(pb, POS_MAX_BITS) || !f32_within(vb, VEL_MAX_BITS)) return NSM_ERR_VALUE;
    pos_turns = nsm_acc_from_f32_bits(pb, &ok);
    vel_turns_s = nsm_from_f32_bits(vb, &ok);
    if (!ok) return NSM_ERR_VALUE;
    /* Fixed: 2*pi in Q15.16 is 4.1e-7 relative off (2.6e-6 rad per turn), far below any encoder LSB. */
    enc->pos_rad = nsm_acc_scale(pos_turns, TWO_PI);
    enc->vel_rad_s = nsm_mul(vel_turns_s, TWO_PI);
    return NSM_OK;
}

int nsm_proto_encode_encoder(uint8_t axis, const nsm_proto_encoder *enc, nsm_can_frame *f)
{
    uint32_t pb;
    uint32_t vb;
    if (!valid_axis(axis) || enc == NULL || f == NULL) return NSM_ERR_ARG;
    if (!nsm_is_finite(nsm_acc_to_real(enc->pos_rad)) || !nsm_is_finite(enc->vel_rad_s)) return NSM_ERR_VALUE;
    pb = nsm_to_f32_bits(nsm_div(nsm_acc_to_real(enc->pos_rad), TWO_PI));
    vb = nsm_to_f32_bits(nsm_div(enc->vel_rad_s, TWO_PI));
    if (!f32_within(pb, POS_MAX_BITS) || !f32_within(vb, VEL_MAX_BITS)) return NSM_ERR_VALUE;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_GET_ENCODER_ESTIMATES), NSM_PROTO_DLC_ENCODER_ESTIMATES);
    put_u32(&f->data[0], pb);
    put_u32(&f->data[4], vb);
    return NSM_OK;
}

/* ---- torque ---- */

int nsm_proto_encode_torque(uint8_t axis, nsm_real tau_Nm, nsm_can_frame *f)
{
    uint32_t bits;
    if (!valid_axis(axis) || f == NULL) return NSM_ERR_ARG;
    if (!nsm_is_finite(tau_Nm)) return NSM_ERR_VALUE;
    bits = nsm_to_f32_bits(tau_Nm);
    if (!f32_within(bits, TORQUE_MAX_BITS)) return NSM_ERR_VALUE;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_SET_INPUT_TORQUE), NSM_PROTO_DLC_SET_INPUT_TORQUE);
    put_u32(&f->data[0], bits);
    return NSM_OK;
}

int nsm_proto_decode_torque(const nsm_can_frame *f, uint8_t *axis, nsm_real *tau_Nm)
{
    uint8_t ax;
    uint32_t bits;
    int ok = 1;
    nsm_real v;
    int rc;
    if (axis == NULL || tau_Nm == NULL) return NSM_ERR_ARG;
    rc = check_drive_frame(f, NSM_CMD_SET_INPUT_TORQUE, NSM_PROTO_DLC_SET_INPUT_TORQUE, &ax);
    if (rc != NSM_OK) return rc;
    bits = get_u32(&f->data[0]);
    if (!f32_within(bits, TORQUE_MAX_BITS)) return NSM_ERR_VALUE;
    v = nsm_from_f32_bits(bits, &ok);
    if (!ok) return NSM_ERR_VALUE;
    *tau_Nm = v;
    *axis = ax;
    return NSM_OK;
}

/* ---- axis state, controller mode, estop, clear errors ---- */

int nsm_proto_encode_set_axis_state(uint8_t axis, uint32_t state, nsm_can_frame *f)
{
    if (!valid_axis(axis) || f == NULL) return NSM_ERR_ARG;
    if (state > 255u) return NSM_ERR_VALUE;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_SET_AXIS_STATE), NSM_PROTO_DLC_SET_AXIS_STATE);
    put_u32(&f->data[0], state);
    return NSM_OK;
}

int nsm_proto_decode_set_axis_state(const nsm_can_frame *f, uint8_t *axis, uint32_t *state)
{
    uint8_t ax;
    int rc;
    if (axis == NULL || state == NULL) return NSM_ERR_ARG;
    rc = check_drive_frame(f, NSM_CMD_SET_AXIS_STATE, NSM_PROTO_DLC_SET_AXIS_STATE, &ax);
    if (rc != NSM_OK) return rc;
    *state = get_u32(&f->data[0]);
    *axis = ax;
    return NSM_OK;
}

int nsm_proto_encode_controller_mode(uint8_t axis, uint32_t control_mode, uint32_t input_mode, nsm_can_frame *f)
{
    if (!valid_axis(axis) || f == NULL) return NSM_ERR_ARG;
    if (control_mode > NSM_PROTO_CONTROL_MODE_MAX || input_mode > NSM_PROTO_INPUT_MODE_MAX) return NSM_ERR_VALUE;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_SET_CONTROLLER_MODE), NSM_PROTO_DLC_SET_CONTROLLER_MODE);
    put_u32(&f->data[0], control_mode);
    put_u32(&f->data[4], input_mode);
    return NSM_OK;
}

int nsm_proto_decode_controller_mode(const nsm_can_frame *f, uint8_t *axis, uint32_t *control_mode,
                                     uint32_t *input_mode)
{
    uint8_t ax;
    int rc;
    if (axis == NULL || control_mode == NULL || input_mode == NULL) return NSM_ERR_ARG;
    rc = check_drive_frame(f, NSM_CMD_SET_CONTROLLER_MODE, NSM_PROTO_DLC_SET_CONTROLLER_MODE, &ax);
    if (rc != NSM_OK) return rc;
    *control_mode = get_u32(&f->data[0]);
    *input_mode = get_u32(&f->data[4]);
    *axis = ax;
    return NSM_OK;
}

int nsm_proto_encode_estop(uint8_t axis, nsm_can_frame *f)
{
    if (!valid_axis(axis) || f == NULL) return NSM_ERR_ARG;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_ESTOP), NSM_PROTO_DLC_ESTOP);
    return NSM_OK;
}

int nsm_proto_decode_estop(const nsm_can_frame *f, uint8_t *axis)
{
    if (axis == NULL) return NSM_ERR_ARG;
    return check_drive_frame(f, NSM_CMD_ESTOP, NSM_PROTO_DLC_ESTOP, axis);
}

int nsm_proto_encode_clear_errors(uint8_t axis, uint8_t identify, nsm_can_frame *f)
{
    if (!valid_axis(axis) || f == NULL) return NSM_ERR_ARG;
    if (identify > 1u) return NSM_ERR_VALUE;
    frame_start(f, nsm_proto_id(axis, NSM_CMD_CLEAR_ERRORS), NSM_PROTO_DLC_CLEAR_ERRORS);
    f->data[0] = identify;
    return NSM_OK;
}

int nsm_proto_decode_clear_errors(const nsm_can_frame *f, uint8_t *axis, uint8_t *identify)
{
    uint8_t ax;
    int rc;
    if (axis == NULL || identify == NULL) return NSM_ERR_ARG;
    rc = check_drive_frame(f, NSM_CMD_CLEAR_ERRORS, NSM_PROTO_DLC_CLEAR_ERRORS, &ax);
    if (rc != NSM_OK) return rc;
    *identify = f->data[0];
    *axis = ax;
    return NSM_OK;
}

/* ---- Board_Status ---- */

static uint16_t tick_time_raw(uint32_t ns)
{
    uint32_t raw = ns / 100u + (ns % 100u >= 50u ? 1u : 0u);
    return raw > 0xFFFFu ? (uint16_t)0xFFFFu : (uint16_t)raw;
}

int nsm_proto_encode_status(const nsm_proto_status *st, nsm_can_frame *f)
{
    if (st == NULL || f == NULL) return NSM_ERR_ARG;
    frame_start(f, NSM_PROTO_BOARD_STATUS_ID, NSM_PROTO_DLC_BOARD_STATUS);
    f->data[0] = st->ctrl_state;
    f->data[1] = st->fault_code;
    f->data[2] = (uint8_t)(sat_bits(st->ctrl_law, 15u) | (uint8_t)(sat_bits(st->drives_alive, 3u) << 4)
                           | (uint8_t)(sat_bits(st->torque_saturated, 3u) << 6));
    f->data[3] = sat_u8(st->tick_overruns);
    put_u16(&f->data[4], tick_time_raw(st->tick_time_max_ns));
    f->data[6] = sat_u8(st->can_tx_errors);
    f->data[7] = sat_u8(st->can_rx_errors);
    return NSM_OK;
}

int nsm_proto_decode_status(const nsm_can_frame *f, nsm_proto_status *st)
{
    if (f == NULL || st == NULL) return NSM_ERR_ARG;
    if (f->id != NSM_PROTO_BOARD_STATUS_ID || f->dlc != NSM_PROTO_DLC_BOARD_STATUS) return NSM_ERR_FRAME;
    st->ctrl_state = f->data[0];
    st->fault_code = f->data[1];
    st->ctrl_law = (uint8_t)(f->data[2] & 0x0Fu);
    st->drives_alive = (uint8_t)((f->data[2] >> 4) & 0x03u);
    st->torque_saturated = (uint8_t)((f->data[2] >> 6) & 0x03u);
    st->tick_overruns = f->data[3];
    st->tick_time_max_ns = (uint32_t)get_u16(&f->data[4]) * 100u;
    st->can_tx_errors = f->data[6];
    st->can_rx_errors = f->data[7];
    return NSM_OK;
}

/* ---- Board_Telemetry ---- */

/* 1e5 (Err LSB) does not fit Q15.16: scale by 2^5 exactly, then by 3125. */
#define SX_INV_LSB NSM_R(10000.0)
#define ERR_INV_LSB_ODD NSM_R(3125.0)
#define ERR_INV_LSB_SHIFT 5

static int32_t scaled_s16(nsm_real x, nsm_real inv_lsb)
{
    if (!nsm_is_finite(x)) return x > 0 ? 32767 : (x < 0 ? -32768 : 0);
    return nsm_to_scaled_int(x, inv_lsb, -32768, 32767);
}

int nsm_proto_encode_telemetry(const nsm_proto_telemetry *tm, nsm_can_frame *f)
{
    unsigned i;
    if (tm == NULL || f == NULL) return NSM_ERR_ARG;
    frame_start(f, NSM_PROTO_BOARD_TELEMETRY_ID, NSM_PROTO_DLC_BOARD_TELEMETRY);
    for (i = 0; i < 2u; i++) {
        put_u16(&f->data[2u * i], u16_from_s16(scaled_s16(tm->sx_m_s[i], SX_INV_LSB)));
        put_u16(&f->data[4u + 2u * i],
                u16_from_s16(scaled_s16(nsm_ldexp(tm->err_m[i], ERR_INV_LSB_SHIFT), ERR_INV_LSB_ODD)));
    }
    return NSM_OK;
}

int nsm_proto_decode_telemetry(const nsm_can_frame *f, nsm_proto_telemetry *tm)
{
    unsigned i;
    if (f == NULL || tm == NULL) return NSM_ERR_ARG;
    if (f->id != NSM_PROTO_BOARD_TELEMETRY_ID || f->dlc != NSM_PROTO_DLC_BOARD_TELEMETRY) return NSM_ERR_FRAME;
    for (i = 0; i < 2u; i++) {
        int32_t sx = s16_from_u16(get_u16(&f->data[2u * i]));
        int32_t er = s16_from_u16(get_u16(&f->data[4u + 2u * i]));
        tm->sx_m_s[i] = nsm_div(nsm_from_int(sx), SX_INV_LSB);
        tm->err_m[i] = nsm_ldexp(nsm_div(nsm_from_int(er), ERR_INV_LSB_ODD), -ERR_INV_LSB_SHIFT);
    }
    return NSM_OK;
}
