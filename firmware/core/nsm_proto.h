/**
 * @file nsm_proto.h
 * CAN codec for every message of firmware/protocol/nsmc_arm.dbc (the one
 * source of truth; tests/vectors/can_golden.json checks this codec against it).
 *
 * Drive messages are ODrive firmware 0.6.x "CAN Simple" (0.6.9 or later):
 * 11-bit id = node_id << 5 | cmd_id, drive 1 (joint 1) is node 1, drive 2
 * (joint 2) is node 2; little-endian signals. The board's own frames are
 * Board_Status (0x201) and Board_Telemetry (0x202).
 *
 * Every decoder checks the id (NSM_ERR_FRAME if the frame is not its message)
 * and the DLC (NSM_ERR_FRAME unless it equals the DBC length), never reads
 * past dlc, and leaves its outputs untouched on error. Encoders write a
 * complete frame (id, dlc, zero-padded data) or, on error, leave it untouched.
 * Both directions exist for every message: the firmware uses one, tests and
 * the simulation the other.
 */
#ifndef NSM_PROTO_H
#define NSM_PROTO_H

#include <stdint.h>

#include "nsm_err.h"
#include "nsm_hal.h"
#include "nsm_scalar.h"

/** Bits of the cmd field of a CAN Simple id. */
#define NSM_PROTO_CMD_BITS 5u
/** Mask of the cmd field of a CAN Simple id. */
#define NSM_PROTO_CMD_MASK 0x1Fu
/** Number of drives (axes 1 and 2). */
#define NSM_PROTO_AXES 2u
/** Pseudo axis number of the board's own frames in nsm_proto_addr. */
#define NSM_PROTO_AXIS_BOARD 0u

/** CAN Simple command ids (low 5 bits of a drive frame id). */
typedef enum {
    NSM_CMD_HEARTBEAT = 0x01,             /**< drive -> board, 10 ms, DLC 8 */
    NSM_CMD_ESTOP = 0x02,                 /**< board -> drive, DLC 0 */
    NSM_CMD_SET_AXIS_STATE = 0x07,        /**< board -> drive, DLC 8 (bytes 4..7 zero) */
    NSM_CMD_GET_ENCODER_ESTIMATES = 0x09, /**< drive -> board, 1 ms, DLC 8 */
    NSM_CMD_SET_CONTROLLER_MODE = 0x0B,   /**< board -> drive, DLC 8 */
    NSM_CMD_SET_INPUT_TORQUE = 0x0E,      /**< board -> drive, 1 ms, DLC 8 (bytes 4..7 zero) */
    NSM_CMD_CLEAR_ERRORS = 0x18           /**< board -> drive, DLC 1 */
} nsm_proto_cmd;

/** Low 5 bits of the board's frame ids (the "cmd" of nsm_proto_addr for axis 0). */
typedef enum {
    NSM_BOARD_CMD_STATUS = 0x01,    /**< Board_Status, 0x201 */
    NSM_BOARD_CMD_TELEMETRY = 0x02, /**< Board_Telemetry, 0x202 */
    NSM_BOARD_CMD_REQUEST = 0x04,   /**< Board_Request, 0x204 (host -> board) */
    NSM_BOARD_CMD_REPLY = 0x05,     /**< Board_Reply, 0x205 (board -> host) */
    NSM_BOARD_CMD_VERSION = 0x06    /**< Board_Version, 0x206 (board -> host, on request) */
} nsm_proto_board_cmd;

/** CAN Simple node of the board (ids 0x200..0x21F); no drive may use it (the drives are nodes 1, 2). */
#define NSM_PROTO_BOARD_NODE 0x10u
#define NSM_PROTO_BOARD_STATUS_ID 0x201u    /**< Board_Status, every 10 ms */
#define NSM_PROTO_BOARD_REQUEST_ID 0x204u   /**< Board_Request (nsm_board.h) */
#define NSM_PROTO_BOARD_REPLY_ID 0x205u     /**< Board_Reply (nsm_board.h) */
#define NSM_PROTO_BOARD_VERSION_ID 0x206u   /**< Board_Version (nsm_board.h) */
#define NSM_PROTO_BOARD_TELEMETRY_ID 0x202u /**< Board_Telemetry, every 10 ms (telemetry_period_ticks) */

/* DLCs, as in the DBC. */
#define NSM_PROTO_DLC_HEARTBEAT 8u
#define NSM_PROTO_DLC_ESTOP 0u
#define NSM_PROTO_DLC_SET_AXIS_STATE 8u
#define NSM_PROTO_DLC_ENCODER_ESTIMATES 8u
#define NSM_PROTO_DLC_SET_CONTROLLER_MODE 8u
#define NSM_PROTO_DLC_SET_INPUT_TORQUE 8u
#define NSM_PROTO_DLC_CLEAR_ERRORS 1u
#define NSM_PROTO_DLC_BOARD_STATUS 8u
#define NSM_PROTO_DLC_BOARD_TELEMETRY 8u
#define NSM_PROTO_DLC_BOARD_REQUEST 8u
#define NSM_PROTO_DLC_BOARD_REPLY 8u
#define NSM_PROTO_DLC_BOARD_VERSION 8u

/* ODrive firmware 0.6.x values (DBC value tables; tests/python/test_proto_golden.py checks them).
 * The board only tests Axis_Error != 0; the flags are named for tests and tools. */
#define NSM_AXIS_STATE_UNDEFINED 0u
#define NSM_AXIS_STATE_IDLE 1u
#define NSM_AXIS_STATE_CLOSED_LOOP_CONTROL 8u
#define NSM_CONTROL_MODE_TORQUE 1u
#define NSM_INPUT_MODE_PASSTHROUGH 1u
/** Largest Control_Mode / Input_Mode the codec sends (DBC ranges: POSITION_CONTROL, TUNING). */
#define NSM_PROTO_CONTROL_MODE_MAX 3u
#define NSM_PROTO_INPUT_MODE_MAX 8u
/** ODrive 0.6 ODrive.Error flags (Heartbeat.Axis_Error; 0.5's AxisError values differ). */
#define NSM_AXIS_ERROR_NONE 0x0u
#define NSM_AXIS_ERROR_INITIALIZING 0x1u
#define NSM_AXIS_ERROR_SYSTEM_LEVEL 0x2u
#define NSM_AXIS_ERROR_TIMING_ERROR 0x4u
#define NSM_AXIS_ERROR_MISSING_ESTIMATE 0x8u
#define NSM_AXIS_ERROR_BAD_CONFIG 0x10u
#define NSM_AXIS_ERROR_DRV_FAULT 0x20u
#define NSM_AXIS_ERROR_MISSING_INPUT 0x40u
#define NSM_AXIS_ERROR_DC_BUS_OVER_VOLTAGE 0x100u
#define NSM_AXIS_ERROR_DC_BUS_UNDER_VOLTAGE 0x200u
#define NSM_AXIS_ERROR_DC_BUS_OVER_CURRENT 0x400u
#define NSM_AXIS_ERROR_DC_BUS_OVER_REGEN_CURRENT 0x800u
#define NSM_AXIS_ERROR_CURRENT_LIMIT_VIOLATION 0x1000u
#define NSM_AXIS_ERROR_MOTOR_OVER_TEMP 0x2000u
#define NSM_AXIS_ERROR_INVERTER_OVER_TEMP 0x4000u
#define NSM_AXIS_ERROR_VELOCITY_LIMIT_VIOLATION 0x8000u
#define NSM_AXIS_ERROR_POSITION_LIMIT_VIOLATION 0x10000u
#define NSM_AXIS_ERROR_WATCHDOG_TIMER_EXPIRED 0x1000000u
#define NSM_AXIS_ERROR_ESTOP_REQUESTED 0x2000000u
#define NSM_AXIS_ERROR_SPINOUT_DETECTED 0x4000000u
#define NSM_AXIS_ERROR_BRAKE_RESISTOR_DISARMED 0x8000000u
#define NSM_AXIS_ERROR_THERMISTOR_DISCONNECTED 0x10000000u
#define NSM_AXIS_ERROR_CALIBRATION_ERROR 0x40000000u

/** Largest |Pos_Estimate| accepted, turns: the DBC range (float build), or a range the fixed
 *  build's wide products keep exact (fixed; a joint of this arm never turns that far). */
#if defined(NSM_FIXED) && NSM_FIXED
#define NSM_PROTO_POS_MAX_TURNS 5000
#else
#define NSM_PROTO_POS_MAX_TURNS 1000000
#endif
/** Largest |Vel_Estimate| accepted, turns/s (DBC range). */
#define NSM_PROTO_VEL_MAX_TURNS_S 1000
/** Largest |Input_Torque| accepted, N*m (DBC range). */
#define NSM_PROTO_TORQUE_MAX_NM 1000

/** A classified frame id. */
typedef struct {
    uint8_t axis; /**< 1 or 2 for a drive, NSM_PROTO_AXIS_BOARD for the board's frames */
    uint8_t cmd;  /**< nsm_proto_cmd (drive) or nsm_proto_board_cmd (board) */
} nsm_proto_addr;

/** Heartbeat contents (drive -> board). */
typedef struct {
    uint32_t axis_error;      /**< ODrive axis error bits, 0 = none */
    uint8_t axis_state;       /**< ODrive axis state (NSM_AXIS_STATE_*) */
    uint8_t procedure_result; /**< ODrive procedure result */
    uint8_t trajectory_done;  /**< 0 or 1 (encoder: any non-zero sends 1) */
} nsm_proto_heartbeat;

/** Encoder estimates (drive -> board), converted from turns to rad. */
typedef struct {
    nsm_acc pos_rad;    /**< Pos_Estimate * 2*pi, rad, accumulator format (fixed: Q31.32, finer than any encoder) */
    nsm_real vel_rad_s; /**< Vel_Estimate * 2*pi, rad/s */
} nsm_proto_encoder;

/** Board_Status contents. Every field saturates to its signal's range when encoded. */
typedef struct {
    uint8_t ctrl_state;        /**< nsm_app_state (DBC Ctrl_State) */
    uint8_t fault_code;        /**< nsm_fault (DBC Fault_Code) */
    uint8_t ctrl_law;          /**< nsm_law, 4 bits (0..15) */
    uint8_t drives_alive;      /**< bit 0 drive 1, bit 1 drive 2 (0..3) */
    uint8_t torque_saturated;  /**< bit 0 joint 1, bit 1 joint 2 (0..3) */
    uint32_t tick_overruns;    /**< missed tick deadlines (0..255) */
    uint32_t tick_time_max_ns; /**< longest tick, ns; sent in 0.1 us steps (0..6553.5 us) */
    uint32_t can_tx_errors;    /**< CAN transmit error counter (0..255) */
    uint32_t can_rx_errors;    /**< CAN receive error counter (0..255) */
} nsm_proto_status;

/** Board_Telemetry contents. Encoding rounds to the LSB and saturates to the signal range. */
typedef struct {
    nsm_real sx_m_s[2]; /**< sliding surface S_x, m/s (LSB 1e-4, range -3.2768..3.2767) */
    nsm_real err_m[2];  /**< Cartesian error X - X_d, m (LSB 1e-5, range -0.32768..0.32767) */
} nsm_proto_telemetry;

/** 11-bit id of command cmd for drive axis (1 or 2); 0 if axis or cmd is not part of the protocol. */
uint32_t nsm_proto_id(uint8_t axis, uint8_t cmd);
/** Classify a frame id into (axis, cmd); NSM_ERR_UNKNOWN_ID (addr untouched) if not in the DBC. */
int nsm_proto_classify(uint32_t id, nsm_proto_addr *addr);
/** DLC the DBC gives the message at addr, or -1 if addr is not part of the protocol. */
int nsm_proto_expected_dlc(const nsm_proto_addr *addr);

/** Decode a heartbeat of either drive; *axis = 1 or 2. NSM_ERR_FRAME on a wrong id or DLC. */
int nsm_proto_decode_heartbeat(const nsm_can_frame *f, uint8_t *axis, nsm_proto_heartbeat *hb);
/** The payload of a heartbeat whose id and DLC the caller checked (nsm_proto_classify, nsm_proto_expected_dlc). */
void nsm_proto_decode_heartbeat_payload(const nsm_can_frame *f, nsm_proto_heartbeat *hb);
/** Encode a heartbeat for drive axis. NSM_ERR_ARG for a bad axis. */
int nsm_proto_encode_heartbeat(uint8_t axis, const nsm_proto_heartbeat *hb, nsm_can_frame *f);

/** Decode encoder estimates (float32 turns, turns/s) to rad, rad/s. NSM_ERR_FRAME on a wrong id or
 *  DLC; NSM_ERR_VALUE for NaN/Inf or |pos| > NSM_PROTO_POS_MAX_TURNS or |vel| > NSM_PROTO_VEL_MAX_TURNS_S. */
int nsm_proto_decode_encoder(const nsm_can_frame *f, uint8_t *axis, nsm_proto_encoder *enc);
/** The payload of encoder estimates whose id and DLC the caller checked: nsm_proto_decode_encoder without the id
 *  and DLC checks (NSM_OK or NSM_ERR_VALUE). */
int nsm_proto_decode_encoder_payload(const nsm_can_frame *f, nsm_proto_encoder *enc);
/** Encode encoder estimates (rad, rad/s -> float32 turns; fixed build: from Q15.16 resolution, for tests
 *  and simulation). NSM_ERR_ARG bad axis; NSM_ERR_VALUE as the decoder. */
int nsm_proto_encode_encoder(uint8_t axis, const nsm_proto_encoder *enc, nsm_can_frame *f);

/** Encode Set_Input_Torque (N*m -> float32). NSM_ERR_ARG bad axis; NSM_ERR_VALUE if not finite or
 *  |tau| > NSM_PROTO_TORQUE_MAX_NM (nothing is written: never send such a torque). */
int nsm_proto_encode_torque(uint8_t axis, nsm_real tau_Nm, nsm_can_frame *f);
/** Decode Set_Input_Torque, N*m. NSM_ERR_FRAME wrong id/DLC; NSM_ERR_VALUE NaN/Inf or out of range. */
int nsm_proto_decode_torque(const nsm_can_frame *f, uint8_t *axis, nsm_real *tau_Nm);

/** Encode Set_Axis_State. NSM_ERR_ARG bad axis; NSM_ERR_VALUE if state > 255 (DBC range). */
int nsm_proto_encode_set_axis_state(uint8_t axis, uint32_t state, nsm_can_frame *f);
/** Decode Set_Axis_State (raw 32-bit requested state). NSM_ERR_FRAME wrong id/DLC. */
int nsm_proto_decode_set_axis_state(const nsm_can_frame *f, uint8_t *axis, uint32_t *state);

/** Encode Set_Controller_Mode. NSM_ERR_ARG bad axis; NSM_ERR_VALUE if control_mode > NSM_PROTO_CONTROL_MODE_MAX
 *  or input_mode > NSM_PROTO_INPUT_MODE_MAX. */
int nsm_proto_encode_controller_mode(uint8_t axis, uint32_t control_mode, uint32_t input_mode, nsm_can_frame *f);
/** Decode Set_Controller_Mode (raw values). NSM_ERR_FRAME wrong id/DLC. */
int nsm_proto_decode_controller_mode(const nsm_can_frame *f, uint8_t *axis, uint32_t *control_mode,
                                     uint32_t *input_mode);

/** Encode Estop (DLC 0). NSM_ERR_ARG bad axis. */
int nsm_proto_encode_estop(uint8_t axis, nsm_can_frame *f);
/** Decode Estop. NSM_ERR_FRAME wrong id/DLC. */
int nsm_proto_decode_estop(const nsm_can_frame *f, uint8_t *axis);

/** Encode Clear_Errors (identify 0 or 1). NSM_ERR_ARG bad axis; NSM_ERR_VALUE if identify > 1. */
int nsm_proto_encode_clear_errors(uint8_t axis, uint8_t identify, nsm_can_frame *f);
/** Decode Clear_Errors. NSM_ERR_FRAME wrong id/DLC. */
int nsm_proto_decode_clear_errors(const nsm_can_frame *f, uint8_t *axis, uint8_t *identify);

/** Encode Board_Status; every field saturates to its signal range. Returns NSM_OK. */
int nsm_proto_encode_status(const nsm_proto_status *st, nsm_can_frame *f);
/** Decode Board_Status (tick_time_max_ns = raw * 100). NSM_ERR_FRAME wrong id/DLC. */
int nsm_proto_decode_status(const nsm_can_frame *f, nsm_proto_status *st);

/** Encode Board_Telemetry; rounds, saturates to the signal range (NaN sends 0). Returns NSM_OK. */
int nsm_proto_encode_telemetry(const nsm_proto_telemetry *tm, nsm_can_frame *f);
/** Decode Board_Telemetry to m/s and m. NSM_ERR_FRAME wrong id/DLC. */
int nsm_proto_decode_telemetry(const nsm_can_frame *f, nsm_proto_telemetry *tm);

#endif /* NSM_PROTO_H */
