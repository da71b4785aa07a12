/**
 * @file nsm_traj.h
 * Desired Cartesian trajectories with analytic position (m), velocity (m/s)
 * and acceleration (m/s^2): the paper's circle, a smooth point-to-point move
 * (quintic, zero velocity and acceleration at both ends) and a hold.
 * Time is integer microseconds since the segment start, so that long runs
 * accumulate no rounding drift.
 */
#ifndef NSM_TRAJ_H
#define NSM_TRAJ_H

#include "nsm_kin.h"

/** Kind of trajectory segment. */
typedef enum {
    NSM_TRAJ_HOLD = 0,   /**< stay at p0 */
    NSM_TRAJ_MOVE = 1,   /**< quintic from p0 (velocity v0) to p1 (at rest) in duration_us, then hold at p1 */
    NSM_TRAJ_CIRCLE = 2  /**< circle around centre, radius, period_us, starting at phase0 */
} nsm_traj_kind;

/** One trajectory segment. */
typedef struct {
    nsm_traj_kind kind;
    nsm_vec2 p0_m;        /**< HOLD point / MOVE start / CIRCLE centre (m) */
    nsm_vec2 p1_m;        /**< MOVE end (m) */
    nsm_vec2 v0t_m;       /**< MOVE start velocity times the duration (m; 0 = from rest) */
    nsm_real radius_m;    /**< CIRCLE radius (m) */
    nsm_real phase0_rad;  /**< CIRCLE phase at t = 0 (rad), 0 = +x side of the centre */
    uint32_t duration_us; /**< MOVE duration / CIRCLE period (us) */
} nsm_traj;

/** Desired position, velocity and acceleration at one instant. */
typedef struct {
    nsm_wvec2 x_m;        /**< position, accumulator format (resolution below the tracking error) */
    nsm_vec2 xd_m_s;
    nsm_vec2 xdd_m_s2;
} nsm_traj_sample;

/** Largest start velocity component of nsm_traj_move_from, m/s. */
#define NSM_TRAJ_V0_MAX_M_S 1

/** The paper's circle: centre (0.5, 0) m, radius 0.1 m, 2.5 s per lap, from phase 0. */
void nsm_traj_paper_circle(nsm_traj *tr);
/** A quintic move from p0 to p1 over duration_us (> 0). */
void nsm_traj_move(nsm_traj *tr, const nsm_vec2 *p0_m, const nsm_vec2 *p1_m, uint32_t duration_us);
/** A quintic move from p0, moving at v0 (m/s, each component clamped to +-NSM_TRAJ_V0_MAX_M_S), to p1 at
 *  rest over duration_us (> 0): position and velocity continuous at both ends, acceleration 0 there. */
void nsm_traj_move_from(nsm_traj *tr, const nsm_vec2 *p0_m, const nsm_vec2 *v0_m_s, const nsm_vec2 *p1_m,
                        uint32_t duration_us);
/** A hold at p. */
void nsm_traj_hold(nsm_traj *tr, const nsm_vec2 *p_m);
/** Sample the segment at t_us since its start. */
void nsm_traj_eval(const nsm_traj *tr, uint64_t t_us, nsm_traj_sample *out);
/** Start point of a segment (its value at t = 0). */
void nsm_traj_start(const nsm_traj *tr, nsm_vec2 *p_m);

#endif /* NSM_TRAJ_H */
