/**
 * @file nsm_path.h
 * User paths: the upload format (nsm_path: what a scenario's [path] table, the host ports' path_*
 * parameters and the board protocol carry), its conversion to a trajectory segment (nsm_traj.h) and
 * the checks before it is tracked. A path outside the workspace, the joint limits or the
 * controller's envelope is refused with a reason (nsm_path_reason), never tracked badly.
 *
 * Checks (nsm_path_check), in this order:
 *  - WORKSPACE: every point within r_min..r_max from the shoulder (exact: circle |c| -+ r, the
 *    segment's nearest and farthest points, the hold point; nsm_app_path_limits keeps the margins
 *    NSM_PATH_R_MARGIN_* inside the configured WORKSPACE_LIMIT annulus);
 *  - JOINT_LIMIT: at 65 points along one lap / the whole move (every 1/64 of its duration; a line adds
 *    the ends of its two ramps), the inverse kinematics with the nominal link lengths inside
 *    q_min..q_max on one elbow branch for every point (either branch);
 *  - TOO_FAST: at the same points, every joint speed J^-1 Xdot_d below half qd_max_rad_s (the
 *    OVERSPEED limit; the rest is the tracking transient's margin), and the joint torque the path needs
 *    (nsm_path_torque_peak without gravity: the nominal arm with the envelope's 2 kg payload), below half
 *    tau_max_Nm (the rest for gravity, friction and the transient);
 *  - ENVELOPE (sliding-mode laws: NSMC): ki_m_s2[i] > |1 - k| a_i for each axis i, a_i the path's peak
 *    |Xddot_d| along it and k the estimated/nominal link-length ratio furthest from 1 (docs/design.md,
 *    "The speed envelope of a path": K_i sigma must follow (1 - k) Xdot_d; ki_m_s2 is K_i, or the part of
 *    it that keeps the paper's law within NSM_PATH_E_MAX_M). A straight move (LINE, P2P) accelerates both axes
 *    at once along its unit vector u, so the error vector's norm, not each axis, must stay within e_max: each
 *    axis gets the share |u_i| of it, K_i tanh(lambda alpha_i e_max |u_i|) (e_max_gain[i] = lambda alpha_i
 *    e_max; 0: no error bound, all of K_i). A straight move also has no lap to learn its inertia torque: that
 *    torque, tau = H J^-1 Xddot_d (the 2 kg inertia), comes from K_d S_q, a Cartesian velocity disturbance
 *    d = k J K_d^-1 tau that the loop (alpha) and the sliding integral (K_i lambda) reject as s / ((s + alpha)
 *    (s + K_i lambda)): the error's peak is at most G |jump of d| for the line's acceleration steps (G =
 *    1 / (e sqrt(alpha K_i lambda)), the step response's peak) and at most min(G |d|, |d'| / (alpha K_i lambda)) for
 *    the p2p's smooth quintic; it must stay below e_max (docs/design.md).
 *
 * No heap, no recursion, bounded loops; both builds (float and fixed).
 */
#ifndef NSM_PATH_H
#define NSM_PATH_H

#include <stdint.h>

#include "nsm_kin.h"
#include "nsm_traj.h"

/** Inertia of the torque check, kg*m^2: the arm of the paper's Table 1 with the envelope's largest payload
 * (2 kg at the tip), a = I1 + m1 lc1^2 + I2' + m2' (l1^2 + lc2'^2), b = m2' l1 lc2', d = I2' + m2' lc2'^2
 * (link 2 with the payload: m2' = 7 kg, lc2' = 0.1857 m, I2' = 0.2356 kg*m^2; Unity test_path checks them). */
#define NSM_PATH_INERTIA_A 2.53580
#define NSM_PATH_INERTIA_B 0.65000
#define NSM_PATH_INERTIA_D 0.47700

/** The error target of the envelope, m: the paper's law's sliding error at the ENVELOPE edge. */
#define NSM_PATH_E_MAX_M 0.0005

/** How far inside the WORKSPACE_LIMIT annulus r_min..r_max a path must stay, m (nsm_app_path_limits): measured
 * in the SIL at k = 0.1 (a hold, 4 s, both builds), a hold at 0.22 m or at 0.78 - 0.81 m ends in a limit cycle near
 * the torque limits (the Jacobian's conditioning there, at the 1/k loop gain), at 0.25 m and 0.70 - 0.76 m it holds
 * within 0.8 N m peak to peak. */
#define NSM_PATH_R_MARGIN_IN_M 0.05
#define NSM_PATH_R_MARGIN_OUT_M 0.06

/** Path types (nsm_path.type; values never change meaning). */
typedef enum {
    NSM_PATH_DEFAULT = 0, /**< the configuration's own path (the paper's circle), not checked */
    NSM_PATH_CIRCLE = 1,  /**< centre a_m, radius_m, period_us per lap, phase0_rad, dir */
    NSM_PATH_LINE = 2,    /**< a_m -> b_m in a straight line, trapezoidal speed within v_max, a_max */
    NSM_PATH_P2P = 3,     /**< a_m -> b_m, quintic (rest to rest, smooth), shortest within v_max, a_max */
    NSM_PATH_HOLD = 4     /**< hold a_m for period_us */
} nsm_path_type;

/** Why a path is refused (values never change meaning). */
typedef enum {
    NSM_PATH_OK = 0,
    NSM_PATH_BAD_ARG = 1,     /**< unknown type, a value not finite, radius <= 0, period not in 0.1..32 s,
                                   a limit <= 0, a line shorter than 0.1 mm or longer than 32 s */
    NSM_PATH_WORKSPACE = 2,   /**< a point outside r_min..r_max */
    NSM_PATH_JOINT_LIMIT = 3, /**< no elbow branch keeps every joint angle inside its limits */
    NSM_PATH_TOO_FAST = 4,    /**< a joint speed above half qd_max_rad_s, or a joint torque above half tau_max_Nm */
    NSM_PATH_ENVELOPE = 5     /**< an acceleration the sliding integral cannot follow: ki_m_s2 <= |1 - k| a */
} nsm_path_reason;

/** A user path (the upload format; units in the names). */
typedef struct {
    uint32_t type;       /**< nsm_path_type */
    nsm_vec2 a_m;        /**< CIRCLE centre; LINE / P2P start; HOLD point, m */
    nsm_vec2 b_m;        /**< LINE / P2P end, m */
    nsm_real radius_m;   /**< CIRCLE radius, m */
    nsm_real phase0_rad; /**< CIRCLE phase at the start, rad (0 = +x of the centre) */
    int32_t dir;         /**< CIRCLE: -1 clockwise, otherwise counter-clockwise */
    uint32_t period_us;  /**< CIRCLE period (one lap); HOLD duration, us */
    nsm_real v_max_m_s;  /**< LINE / P2P speed limit, m/s */
    nsm_real a_max_m_s2; /**< LINE / P2P acceleration limit, m/s^2 */
} nsm_path;

/** What nsm_path_check checks against (nsm_app_path_limits fills it from a configuration). */
typedef struct {
    nsm_geom geom; /**< nominal link lengths, m */
    nsm_real r_min_m, r_max_m; /**< the annulus every point must lie in, m */
    nsm_real q_min_rad[2], q_max_rad[2];
    nsm_real qd_max_rad_s; /**< the OVERSPEED limit, rad/s (the path may use half) */
    nsm_real ki_m_s2[2];   /**< the part of K_i a path may use, m/s^2 (nsm_app_path_limits: K_i with the online scale
                                estimate k^, else K_i tanh(lambda alpha_i NSM_PATH_E_MAX_M)); checked only if envelope */
    nsm_real ki_full_m_s2[2]; /**< K_i, m/s^2 (a straight move's share of the error needs it whole) */
    nsm_real e_max_gain[2];   /**< lambda alpha_i NSM_PATH_E_MAX_M, dimensionless: the paper's law's error bound
                                   (0 with k^: no bound, ki_m_s2 = K_i) */
    nsm_real k_dev;        /**< max |1 - estimated/nominal link length| */
    nsm_real k_max;        /**< max estimated/nominal link length (the loop's 1/k gain at its lowest) */
    nsm_real kd_Nms_rad[2]; /**< K_d per joint, N*m*s/rad (a straight move's un-learned inertia torque goes through it) */
    nsm_real
        sqrt_ab_1_s; /**< sqrt(alpha_1 K_i,1 lambda), 1/s: the rates of the Cartesian loop and its sliding integral */
    nsm_real tau_max_Nm[2];   /**< joint torque limits, N*m (the path may use half) */
    nsm_real inertia_kgm2[3]; /**< the inertia the torque check assumes, H = [[a + 2 b c2, d + b c2], [d + b c2,
                                    d]]: a, b, d, kg*m^2 (NSM_PATH_INERTIA_*: Table 1 with a 2 kg payload) */
    int envelope;          /**< 1: check the K_i condition (the NSMC law) */
} nsm_path_limits;

/** A joint's limits as unit vectors (nsm_path_scan: computed once per check). */
typedef struct {
    nsm_real len, cl, sl, ch, sh;
} nsm_path_arc;

/** nsm_path_check a few points at a time (the board spreads a SET_PARAM's check over ticks, nsm_board.c):
 * nsm_path_scan_begin, then nsm_path_scan_step until it returns 1, then reason. */
typedef struct {
    nsm_path_arc arc[2];
    nsm_vec2 u;         /**< a straight move's unit vector */
    nsm_real gain_s[2]; /**< max |J K_d^-1 H J^-1 u| so far per elbow branch, s */
    int ok[2], fast[2], straight;
    unsigned k, n; /**< next point, number of points */
    int done;
    nsm_path_reason reason; /**< the result once done (NSM_PATH_OK: passed) */
} nsm_path_scan;

/** The trajectory segment of p (DEFAULT: leaves *tr unchanged). NSM_PATH_OK or NSM_PATH_BAD_ARG. */
nsm_path_reason nsm_path_build(const nsm_path *p, nsm_traj *tr);
/** Check a segment against lim (see the file comment). NSM_PATH_OK or the first reason found. */
nsm_path_reason nsm_path_check(const nsm_traj *tr, const nsm_path_limits *lim);
/** Start an incremental nsm_path_check of tr against lim (the workspace is checked here: done at once if it fails). */
void nsm_path_scan_begin(nsm_path_scan *s, const nsm_traj *tr, const nsm_path_limits *lim);
/** Check up to `points` more points (the same tr, lim); 1 once the scan is done (s->reason), else 0. */
int nsm_path_scan_step(nsm_path_scan *s, const nsm_traj *tr, const nsm_path_limits *lim, unsigned points);
/** Peak |tau_i| of the nominal inverse dynamics over the check's points, N*m, on one elbow branch (1: sin q2 < 0):
 * tau = H qdd + C(q, qdot) qdot + Y_g g_Nm with qdd = J^-1 (Xddot_d - Jdot qdot), H of inertia_kgm2, g_Nm the
 * gravity amplitudes (g1, g2), N*m (NULL: none). 0 if a point is out of reach or near the singularity, else 1. */
int nsm_path_torque_peak(const nsm_traj *tr, const nsm_path_limits *lim, int branch, const nsm_real g_Nm[2],
                         nsm_vec2 *peak_Nm);
/** Number of check points of a segment (65 along a lap / a move, + 2 for a line's ramp ends; 1 for a hold). */
unsigned nsm_path_points(const nsm_traj *tr);
/** |tau_i| of nsm_path_torque_peak at check point k (0 .. nsm_path_points - 1) alone: one point per call, so a
 * caller in the tick can spread the points over ticks. 0 if k is past the end, out of reach or singular. */
int nsm_path_torque_point(const nsm_traj *tr, const nsm_path_limits *lim, int branch, const nsm_real g_Nm[2],
                          unsigned k, nsm_vec2 *tau_Nm);
/** Name of a reason ("OK", "BAD_ARG", ...), "?" for an unknown value. */
const char *nsm_path_reason_name(nsm_path_reason r);

#endif /* NSM_PATH_H */
