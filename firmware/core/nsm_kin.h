/**
 * @file nsm_kin.h
 * Kinematics of the 2-link planar arm: forward kinematics, Jacobian, its
 * inverse with a determinant guard, and the time derivatives used by the
 * controller. q2 is the elbow angle relative to link 1 (rad); X in m.
 * The same functions give the *estimated* Jacobian when called with the
 * estimated link lengths.
 */
#ifndef NSM_KIN_H
#define NSM_KIN_H

#include "nsm_scalar.h"

/** A 2-vector (joint or Cartesian; units given by the variable name). */
typedef struct { nsm_real v[2]; } nsm_vec2;
/** A 2-vector in the accumulator format (fixed: Q31.32): angles and positions,
 *  whose resolution must exceed the encoder's and the tracking error's. */
typedef struct { nsm_acc v[2]; } nsm_wvec2;
/** A 2x2 matrix, row-major: m[row][col]. */
typedef struct { nsm_real m[2][2]; } nsm_mat2;

/** Link lengths in m (true or estimated). */
typedef struct {
    nsm_real l1_m; /**< shoulder to elbow, m */
    nsm_real l2_m; /**< elbow to end effector, m */
} nsm_geom;

/** sin/cos of q1 and q1+q2, computed once per tick and shared by FK and J. */
typedef struct {
    nsm_real s1, c1;   /**< sin(q1), cos(q1) */
    nsm_real s12, c12; /**< sin(q1+q2), cos(q1+q2) */
    nsm_unit s1u, c1u, s12u, c12u; /**< the same as computed (fixed: Q2.30), for products with a length */
    nsm_acc s1w, c1w, s12w, c12w;  /**< the same in the accumulator format */
    nsm_acc s2w;       /**< sin(q2), accumulator format (determinant of J / (l1 l2)) */
} nsm_trig;

/** Compute the trigonometric terms for joint angles q (rad). */
void nsm_kin_trig(const nsm_wvec2 *q_rad, nsm_trig *t);
/** Forward kinematics: end-effector position X (m), in the accumulator format. */
void nsm_kin_fk(const nsm_geom *g, const nsm_trig *t, nsm_wvec2 *x_m);
/** Jacobian dX/dq (m/rad). */
void nsm_kin_jacobian(const nsm_geom *g, const nsm_trig *t, nsm_mat2 *j);
/** Time derivative of the Jacobian for joint velocities qd (rad/s), in m/(rad*s) (the matrix form;
 *  the controller uses nsm_kin_jacobian_dot_mul). */
void nsm_kin_jacobian_dot(const nsm_geom *g, const nsm_trig *t, const nsm_vec2 *qd_rad_s, nsm_mat2 *jd);
/** Jdot(q, qd) * v (m/s^2 for v in rad/s) without forming Jdot: the controller's
 *  d/dt(J^-1) Xr_dot = -J^-1 (Jdot qr_dot) in two products instead of a 2x2 chain. */
void nsm_kin_jacobian_dot_mul(const nsm_geom *g, const nsm_trig *t, const nsm_vec2 *qd_rad_s, const nsm_vec2 *v,
                              nsm_vec2 *y);
/** Determinant of a 2x2 matrix. */
nsm_real nsm_mat2_det(const nsm_mat2 *a);
/** Inverse of a; returns NSM_ERR_SINGULAR (and leaves *inv untouched) if |det| < det_min. */
int nsm_mat2_inv(const nsm_mat2 *a, nsm_real det_min, nsm_mat2 *inv);
/** y = a * x. */
void nsm_mat2_mul_vec(const nsm_mat2 *a, const nsm_vec2 *x, nsm_vec2 *y);
/** c = a * b. */
void nsm_mat2_mul(const nsm_mat2 *a, const nsm_mat2 *b, nsm_mat2 *c);
/** Inverse Jacobian in closed form from the reciprocal link lengths inv_l = {1/l1, 1/l2} (1/m):
 *  J^-1 = [[c12/l1, s12/l1], [-(c1/l2 + c12/l1), -(s1/l2 + s12/l1)]] / sin q2, formed in the
 *  accumulator format. Returns NSM_ERR_SINGULAR (jinv untouched) if |sin q2| < sin_q2_min. */
int nsm_kin_jacobian_inv(const nsm_real inv_l[2], const nsm_trig *t, nsm_real sin_q2_min, nsm_mat2 *jinv);
/** Newton steps of nsm_kin_ik (bounded; each moves a joint at most NSM_KIN_IK_STEP_RAD). */
#define NSM_KIN_IK_ITERS 8u
/** Largest joint change of one Newton step of nsm_kin_ik, rad. */
#define NSM_KIN_IK_STEP_RAD NSM_R(0.5)
/** Largest residual |f(q) - x| per axis that nsm_kin_ik accepts, m. */
#define NSM_KIN_IK_TOL_M NSM_R(1e-4)
/** Joint angles q_rad (rad) with f(q) = x_m (m) for the link lengths g: NSM_KIN_IK_ITERS Newton steps
 *  q += J^-1(q) (x - f(q)) from q0_rad, so the elbow branch of q0 is kept. Returns NSM_OK, NSM_ERR_SINGULAR (a step met
 *  |sin q2| < sin_q2_min) or NSM_ERR_VALUE (residual above NSM_KIN_IK_TOL_M: out of reach); q_rad untouched then. */
int nsm_kin_ik(const nsm_geom *g, const nsm_wvec2 *q0_rad, const nsm_vec2 *x_m, nsm_real sin_q2_min, nsm_wvec2 *q_rad);
/** d/dt(J^-1) = -J^-1 * Jdot * J^-1 (the matrix form, a test reference for the controller's vector form). */
void nsm_kin_inv_dot(const nsm_mat2 *jinv, const nsm_mat2 *jdot, nsm_mat2 *jinv_dot);

#endif /* NSM_KIN_H */
