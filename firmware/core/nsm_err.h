/**
 * @file nsm_err.h
 * Error returns of the firmware's functions (negative, stable values) and the
 * fault codes that go out on CAN (Board_Status.Fault_Code; numbered forever,
 * mirrored in the DBC's value table firmware/protocol/nsmc_arm.dbc).
 */
#ifndef NSM_ERR_H
#define NSM_ERR_H

/** Function return codes: 0 is success, errors are negative and never renumbered. */
typedef enum {
    NSM_OK = 0,
    NSM_ERR_ARG = -1,        /**< invalid argument (programmer error) */
    NSM_ERR_SINGULAR = -2,   /**< matrix determinant below the guard */
    NSM_ERR_FRAME = -3,      /**< CAN frame malformed (length, id) */
    NSM_ERR_VALUE = -4,      /**< value out of range or not finite */
    NSM_ERR_UNKNOWN_ID = -5, /**< CAN id not part of the protocol */
    NSM_ERR_FULL = -6,       /**< queue or mailbox full */
    NSM_ERR_EMPTY = -7,      /**< nothing to receive */
    NSM_ERR_CONFIG = -8,     /**< configuration rejected */
    NSM_ERR_BUS_OFF = -9,    /**< CAN controller bus-off: nsm_hal_can_send refuses every frame */
    NSM_ERR_STATE = -10      /**< not allowed in the current state */
} nsm_err;

/** Fault codes reported in Board_Status.Fault_Code. Values never change meaning. */
typedef enum {
    NSM_FAULT_NONE = 0,
    NSM_FAULT_FEEDBACK_TIMEOUT = 1,        /**< an encoder frame missing for too many ticks */
    NSM_FAULT_FEEDBACK_STALE = 2,          /**< encoder data repeated / not fresh */
    NSM_FAULT_BAD_MEASUREMENT = 3,         /**< NaN/Inf or out-of-range measurement */
    NSM_FAULT_NONFINITE_OUTPUT = 4,        /**< the controller produced a non-finite torque */
    NSM_FAULT_DRIVE_ERROR = 5,             /**< a drive reported a non-zero axis error */
    NSM_FAULT_DRIVE_LEFT_CLOSED_LOOP = 6,  /**< a drive left closed-loop control while tracking */
    NSM_FAULT_ENABLE_TIMEOUT = 7,          /**< drives did not reach closed loop in time */
    NSM_FAULT_JOINT_LIMIT = 8,             /**< a joint angle outside its limits */
    NSM_FAULT_WORKSPACE_LIMIT = 9,         /**< end effector outside the workspace */
    NSM_FAULT_SINGULARITY = 10,            /**< estimated Jacobian too close to singular */
    NSM_FAULT_TICK_OVERRUN = 11,           /**< control tick missed its deadline */
    NSM_FAULT_CAN_BUS_OFF = 12,            /**< CAN controller went bus-off */
    NSM_FAULT_CAN_ERROR_PASSIVE = 13,      /**< CAN controller error-passive */
    NSM_FAULT_ESTOP = 14,                  /**< estop requested */
    NSM_FAULT_ASSERT = 15,                 /**< internal assertion failed */
    NSM_FAULT_CONFIG_INVALID = 16,         /**< configuration rejected at start */
    NSM_FAULT_HEARTBEAT_TIMEOUT = 17,      /**< a drive's heartbeat missing for too long while enabled */
    NSM_FAULT_OVERSPEED = 18,              /**< a joint faster than the configured speed limit (a runaway) */
    NSM_FAULT_TRACKING_ERROR = 19,         /**< the end effector too far from the reference for too long */
    NSM_FAULT_TORQUE_SATURATION = 20,      /**< a closed-loop state with a torque at its limit too much of the time */
    NSM_FAULT_OSCILLATION = 21,            /**< too much torque power in the high band (a limit cycle), any closed-loop state */
    NSM_FAULT_TRACKING_DIVERGED = 22,      /**< the error (tracking or end hold) grew far above the one it had converged to */
    NSM_FAULT_SAFE_STATE_UNCONFIRMED = 23, /**< in FAULT, a drive still reports a state other than IDLE after
                                               NSM_SAFE_TRIES_MAX Set_Axis_State(IDLE) (nsm_safe.h) */
    NSM_FAULT_HSE_NOT_READY = 24,          /**< the port's crystal (HSE) did not start: the board stays off the CAN
                                               bus (nsm_app_report_port_fault; not clearable) */
    NSM_FAULT_GRAVITY_LIMIT = 25,          /**< after the gravity settle: the learned gravity plus the path's dynamics
                                               need more than gravity_share of a torque limit (before moving) */
    NSM_FAULT_CONFIG_LOST = 26             /**< at boot the store held a configuration record but neither copy was
                                               valid: the defaults run, and the board does not arm until a SAVE or
                                               a LOAD succeeds (nsm_cfgstore.h; clearable after that) */
} nsm_fault;

#endif /* NSM_ERR_H */
