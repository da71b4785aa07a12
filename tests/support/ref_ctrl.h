/**
 * @file ref_ctrl.h
 * Test support: an independent double-precision implementation of the
 * Theorem 2 step (eqs. 12-26, as read in docs/design.md), written from the
 * equations with closed-form inverse Jacobians, sharing no code with
 * firmware/core. The Unity tests compare the float and fixed builds with it.
 */
#ifndef REF_CTRL_H
#define REF_CTRL_H

/** Gains and geometry (SI units), mirrors nsm_ctrl_config for the NSMC law. */
typedef struct {
    double kd[2], alpha[2], ki[2], kappa, gamma, lambda, gamma_norm;
    int sigma_smooth;
    double l1, l2;     /**< nominal link lengths, m */
    double l1h, l2h;   /**< estimated link lengths, m */
    double tau_max[2]; /**< N m */
} ref_cfg;

/** Controller state. */
typedef struct {
    int started;
    double sd[2], sigma[2], w[2][4];
} ref_state;

/** Step output. */
typedef struct {
    double tau[2], sx[2], se[2], qr_dot[2], sq[2], qdd_cont[2];
    int saturated;
} ref_out;

/** One step of dt seconds; xd_*: desired position, velocity, acceleration. */
void ref_ctrl_step(const ref_cfg *c, ref_state *s, const double q[2], const double qd[2], const double x_des[2],
                   const double xd_des[2], const double xdd_des[2], double dt, ref_out *o);

#endif /* REF_CTRL_H */
