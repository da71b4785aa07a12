/**
 * @file nsm_board.h
 * The board protocol (firmware/protocol/nsmc_arm.dbc: Board_Request, Board_Reply, Board_Version):
 * a host configures and commands the board over CAN. The board is CAN Simple node 0x10
 * (NSM_PROTO_BOARD_NODE, ids 0x200..0x21F), never a drive's node. Every Board_Request gets one
 * Board_Reply with the request's Op and Seq and a result code; VERSION is followed by Board_Version.
 *
 * Ops: GET_PARAM / SET_PARAM by id (the index in the one parameter table, nsm_param_table.h; the
 * value is an IEEE-754 single in the table's unit, checked against its range); DEFAULTS; CLEAR_FAULTS;
 * START (law and preset in Param_Id's low and high byte, 0xFF = keep); STOP; ESTOP; VERSION;
 * SAVE (the configuration in force as the next record of nsm_cfgstore.h; only at rest with both drives
 * reporting IDLE, as the erase stalls the board: ~1-2 s on the STM32F405) and LOAD (the newest valid
 * record, at rest); both reply the record's sequence number in Value. Writes (SET, DEFAULTS, LOAD,
 * START's law and preset) are refused (REFUSED_STATE) unless the arm is at rest under no control: BOOT,
 * WAIT_DRIVES without a run requested, FAULT. Each accepted change counts in Board_Reply.Changes, so a
 * trace shows every change with its id and new value.
 *
 * Part of the portable core: nsm_app calls nsm_board_handle every tick (SIL, Linux port and board
 * run the same code). No heap, bounded loops, integer-only in the fixed-point build.
 */
#ifndef NSM_BOARD_H
#define NSM_BOARD_H

#include <stdint.h>

#include "nsm_app_config.h"
#include "nsm_cfgstore.h"
#include "nsm_hal.h"

/** Board_Request.Op values (DBC value table). */
typedef enum {
    NSM_BOARD_OP_GET_PARAM = 1,
    NSM_BOARD_OP_SET_PARAM = 2,
    NSM_BOARD_OP_SAVE = 3,
    NSM_BOARD_OP_LOAD = 4,
    NSM_BOARD_OP_DEFAULTS = 5,
    NSM_BOARD_OP_CLEAR_FAULTS = 6,
    NSM_BOARD_OP_START = 7,
    NSM_BOARD_OP_STOP = 8,
    NSM_BOARD_OP_ESTOP = 9,
    NSM_BOARD_OP_VERSION = 10
} nsm_board_op;

/** Board_Reply.Result values (DBC value table). */
typedef enum {
    NSM_BOARD_ACCEPTED = 0,
    NSM_BOARD_REFUSED_STATE = 1, /**< not in this state (writes while the arm is controlled; start in FAULT) */
    NSM_BOARD_OUT_OF_RANGE = 2,  /**< value outside the table's range, or a combination the config check refuses */
    NSM_BOARD_UNKNOWN_ID = 3,    /**< no such parameter */
    NSM_BOARD_BUSY = 4,          /**< too many requests in one tick */
    NSM_BOARD_UNKNOWN_OP = 5,
    NSM_BOARD_NO_STORE = 6, /**< SAVE / LOAD: the port has no persistent store */
    /* the configuration check refused the user path (nsm_path_reason r: result 6 + r), nothing changes */
    NSM_BOARD_PATH_BAD_ARG = 7,     /**< path values not buildable (nsm_path.h NSM_PATH_BAD_ARG) */
    NSM_BOARD_PATH_WORKSPACE = 8,   /**< a point of the path outside r_min..r_max */
    NSM_BOARD_PATH_JOINT_LIMIT = 9, /**< no elbow branch keeps the joints inside their limits */
    NSM_BOARD_PATH_TOO_FAST = 10,   /**< a joint speed or torque above half its limit */
    NSM_BOARD_PATH_ENVELOPE = 11,   /**< an acceleration outside the controller's envelope (the K_i condition) */
    NSM_BOARD_STORE_FAILED = 12,    /**< SAVE: an erase, program or the read-back failed (the previous record stays) */
    NSM_BOARD_NO_RECORD = 13        /**< LOAD: no valid record in the store */
} nsm_board_result;

/** Version of the board protocol in Board_Version.Protocol_Version. */
#define NSM_BOARD_PROTOCOL_VERSION 1u
/** Firmware version in Board_Version. */
#define NSM_FW_VERSION_MAJOR 0u
#define NSM_FW_VERSION_MINOR 14u
#ifndef NSM_BUILD_ID
/** Build id in Board_Version (the build passes -DNSM_BUILD_ID=0x<first 8 hex digits of the commit>). */
#define NSM_BUILD_ID 0u
#endif
/** Replies queued for sending (the TX budget may defer them to later ticks). */
#define NSM_BOARD_TXQ 8u

/** Board_Request contents. */
typedef struct {
    uint8_t op, seq;
    uint16_t param_id;
    uint32_t value_bits; /**< IEEE-754 single */
} nsm_board_request;

/** Board_Reply contents. */
typedef struct {
    uint8_t op, seq, result, changes;
    uint32_t value_bits; /**< IEEE-754 single: the parameter's value (GET, SET), else 0 */
} nsm_board_reply;

/** Board_Version contents. */
typedef struct {
    uint8_t protocol_version, fw_major, fw_minor, variant; /**< variant: 0 float, 1 fixed */
    uint32_t build_id;
} nsm_board_version;

/** Points of a user path's check per tick (nsm_path_scan): a write that brings a user path (SET_PARAM, LOAD, START
 *  with a preset) is answered once its 65 - 67 points are checked, 34 ticks later (the whole check in one tick took
 *  up to 2 - 21 ms of the 1 ms tick, tools/stm32/bench_tick.py); until then the configuration is unchanged and every
 *  request but GET_PARAM, VERSION, STOP, ESTOP and CLEAR_FAULTS is REFUSED_STATE (no START before the check passed). */
#define NSM_BOARD_SCAN_POINTS 2u

/** State of the protocol handler (a part of nsm_app). */
typedef struct {
    nsm_can_frame txq[NSM_BOARD_TXQ]; /**< replies and version frames not sent yet, oldest first */
    uint32_t txq_n;
    uint32_t changes; /**< accepted changes since init */
    nsm_cfgstore_info store; /**< the store at boot (nsm_board_boot), then after each SAVE / LOAD */
    int pending;             /**< 1 while a request's user path is checked over ticks (NSM_BOARD_SCAN_POINTS) */
    nsm_board_request pend_rq;   /**< that request (its reply is sent when the check ends) */
    nsm_cfgstore_info pend_info; /**< LOAD: the record's info */
    nsm_app_config pend_cfg;     /**< the configuration it would apply */
    nsm_traj pend_tr;            /**< its user path's segment */
    nsm_path_limits pend_lim;    /**< and the limits it is checked against */
    nsm_path_scan pend_scan;     /**< the check's progress */
} nsm_board;

/** Decode a Board_Request. NSM_ERR_FRAME on a wrong id or DLC. */
int nsm_board_decode_request(const nsm_can_frame *f, nsm_board_request *r);
/** Encode a Board_Request (host side, tests). */
int nsm_board_encode_request(const nsm_board_request *r, nsm_can_frame *f);
/** Encode a Board_Reply. */
int nsm_board_encode_reply(const nsm_board_reply *r, nsm_can_frame *f);
/** Decode a Board_Reply. NSM_ERR_FRAME on a wrong id or DLC. */
int nsm_board_decode_reply(const nsm_can_frame *f, nsm_board_reply *r);
/** Encode a Board_Version. */
int nsm_board_encode_version(const nsm_board_version *v, nsm_can_frame *f);
/** Decode a Board_Version. NSM_ERR_FRAME on a wrong id or DLC. */
int nsm_board_decode_version(const nsm_can_frame *f, nsm_board_version *v);

struct nsm_app_s;
/** Boot: apply the store's newest valid record onto *cfg (the port's configuration), then nsm_app_init(app, cfg);
 *  a lost record (NSM_CFG_LOST) latches CONFIG_LOST until a SAVE or LOAD. Returns nsm_app_init's code. */
int nsm_board_boot(struct nsm_app_s *app, nsm_app_config *cfg);
/** Take this tick's requests (nsm_link's queue), act on them, queue and send the replies within the
 *  tick's TX budget. Called by nsm_app_tick after the drive frames. */
void nsm_board_handle(struct nsm_app_s *app);

#endif /* NSM_BOARD_H */
