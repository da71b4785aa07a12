/**
 * @file nsm_ctrl.h
 * Cartesian tracking controllers for the 2-link arm, selectable at run time:
 *  - NSM_LAW_NSMC: the paper's Theorem 2 (second-order sliding-mode nominal
 *    reference + ADALINE with 4 weights per joint), eqs. 12-26;
 *  - NSM_LAW_ADAPTIVE: Theorem 1, Cartesian adaptive control with the 2-link
 *    regressor (Slotine-Li), using the estimated Jacobian it is given;
 *  - NSM_LAW_PD: Cartesian PD through the estimated inverse Jacobian
 *    (the nominal reference of Remark 7 with K_i = 0, S_d = 0, no learning);
 *  - NSM_LAW_JT_PD: Jacobian-transpose Cartesian PD.
 * nsm_ctrl_step is a pure function of (state, measurement, reference, dt):
 * no clock, no I/O, no heap, bounded loops. See docs/design.md.
 */
#ifndef NSM_CTRL_H
#define NSM_CTRL_H

#include "nsm_kin.h"
#include "nsm_traj.h"

/** Control law selector (values go out on CAN in Board_Status.Ctrl_Law). */
typedef enum {
    NSM_LAW_NSMC = 0,
    NSM_LAW_ADAPTIVE = 1,
    NSM_LAW_PD = 2,
    NSM_LAW_JT_PD = 3
} nsm_law;

/** Number of ADALINE weights per joint (inputs q, qd, qr_dot, qdd_cont). */
#define NSM_ADALINE_INPUTS 4
/** Number of parameters of the 2-link regressor (Theorem 1 baseline). */
#define NSM_REGRESSOR_PARAMS 5

/** Every parameter of the controllers, SI units (in the names or the comments). Units follow from the law
 *  (docs/design.md): S_q = qdot - qr_dot in rad/s, S_x, S_d, S_e, Xr_dot in m/s, sigma in s, and the
 *  ADALINE input x_i = [q_i, qdot_i, qr_dot_i, qdd_cont_i] in [rad, rad/s, rad/s, rad/s^2]. */
typedef struct {
    nsm_law law;
    nsm_real kd[2];          /**< K_d, joint damping on S_q, N*m*s/rad */
    nsm_real alpha[2];       /**< alpha, Cartesian position gain in S_x, 1/s */
    nsm_real ki[2];          /**< K_i, sliding-integral gain, m/s^2 (K_i sigma is a velocity, sigma in s) */
    nsm_real kappa;          /**< kappa, decay rate of S_d, 1/s */
    nsm_real gamma;          /**< Gamma, ADALINE learning rate (same for all weights): w_ik' = -Gamma x_ik S_q_i with
                                  w_ik in N*m per unit of x_ik, so N*m/(rad * [x_ik]^2), i.e. N*m/rad^3,
                                  N*m*s^2/rad^3, N*m*s^2/rad^3, N*m*s^4/rad^3 for q, qdot, qr_dot, qdd_cont:
                                  the inputs mix units, so one Gamma is a number taken in these SI units */
    nsm_real lambda;         /**< lambda, slope of tanh(lambda S_e), s/m */
    nsm_real gamma_norm;     /**< mu of the normalised (Widrow-Hoff alpha-LMS) update
                                  w_i' = -Gamma x_i S_q_i / (1 + mu |x_i|^2); 0: eq. 26 as printed.
                                  1/[x]^2 (|x_i|^2 adds rad^2, rad^2/s^2, rad^2/s^4 as numbers in SI units) */
    int sigma_smooth;        /**< 0: sigma' = sgn(S_e) (paper); 1: sigma' = tanh(lambda S_e) */
    nsm_geom geom_nominal;   /**< link lengths for X = f(q) and Xdot = J(q) qdot, m */
    nsm_geom geom_est;       /**< estimated link lengths for the estimated Jacobian Jh, m */
    nsm_real tau_max_Nm[2];  /**< torque limit per joint, N*m */
    nsm_real sin_q2_min;     /**< singularity guard, dimensionless: |det(Jh)| / (l1h * l2h) = |sin q2| below this is singular */
    nsm_real w_max;          /**< box bound on each ADALINE weight (projection), in the weight's unit: N*m/rad,
                                  N*m*s/rad, N*m*s/rad, N*m*s^2/rad for the inputs q, qdot, qr_dot, qdd_cont */
    nsm_real sigma_max_s;    /**< bound on each component of sigma, s */
    nsm_real gamma_theta;    /**< Theorem 1: regressor adaptation gain, theta' = -Gamma_theta Y_r^T S_q: kg*m^2*s^2/rad^2
                                  for the three inertial parameters (their regressor entries in rad/s^2),
                                  N*m/rad for the two gravity ones (entries cos q, dimensionless) */
    nsm_real theta_max;      /**< Theorem 1: box bound on each parameter estimate, kg*m^2 (theta 1-3) or N*m (4-5) */
    nsm_real kp_jt[2];       /**< JT-PD: Cartesian stiffness, N/m */
    nsm_real kv_jt[2];       /**< JT-PD: Cartesian damping, N*s/m */
    /* Beyond the paper (0 = the paper's law; the envelope preset turns them on, docs/design.md): */
    nsm_real khat_rate; /**< rate of the online Jacobian-scale estimate k^, 1/s: Jh^-1 is used as k^ Jh^-1 and
                                  k^' = -rate k^ (K_i sigma . Xd_dot) / (|Xd_dot|^2 + 1e-3 m^2/s^2), the sliding
                                  integral holding (1 - k/k^) Xd_dot; k^ in [khat_min, khat_max]; 0: k^ = 1 */
    nsm_real khat_min;  /**< lower bound of k^, dimensionless (> 0) */
    nsm_real khat_max;  /**< upper bound of k^, dimensionless (>= khat_min) */
    int learn_in_sat;   /**< 1: the ADALINE keeps learning while a torque saturates (sigma and k^ stay frozen);
                                  0: all integrators frozen (the paper's conditional integration) */
    nsm_real wa_max[2]; /**< bound on |w_i3|, the weight of qdd_cont, per joint, N*m*s^2/rad; 0: w_max */
    int adaline_x0;     /**< the ADALINE's first input: 0 q_i (eq. 23), 1 the gravity shape cos q1 (joint 1),
                                  cos(q1 + q2) (joint 2), dimensionless */
    nsm_real gamma_g;   /**< rate of the gravity estimate, N*m/rad: tau_g = Y_g theta_g with Y_g = [[cos q1,
                                  cos(q1 + q2)], [0, cos(q1 + q2)]], theta_g' = -gamma_g Y_g^T S_q; 0: off */
    nsm_real g_max_Nm[2]; /**< box bound on theta_g (the link-1 and link-2 gravity amplitudes g1, g2), N*m */
    /* The gravity settle (docs/design.md, "The gravity estimate"): the first settle_s of the approach hold
     * the measured joint angles q0 with a joint-space PD and learn theta_g at rest, before the Cartesian
     * law (and its 1/k loop gain) starts: tau = Y_g theta_g - Kp (q - q0) - Kv qdot,
     * theta_g' = -settle_rate Y_g^T (qdot + settle_lambda (q - q0)). */
    nsm_real settle_s;      /**< duration of the gravity settle, s (0: none, the approach starts at once) */
    nsm_real settle_kp[2];  /**< its joint stiffness, N*m/rad */
    nsm_real settle_kv[2];  /**< its joint damping, N*m*s/rad */
    nsm_real settle_lambda; /**< weight of the angle error in the settle's learning signal, 1/s */
    nsm_real settle_rate;   /**< learning rate of theta_g during the settle, N*m/rad */
    nsm_real vel_lpf_rad_s; /**< bandwidth w of a critically damped second-order tracking filter on the measured
                                   joint velocities before the law (no lag on a constant acceleration), rad/s, at most
                                   NSM_VEL_LPF_MAX_RAD_S and w * tick <= 0.5 (0: off, the drive's estimate as it
                                   comes) */
    /* The encoder-resolution schedule (docs/design.md, "Encoder resolution and the velocity estimate"): a coarse
     * encoder's quantisation reaches the torque through the velocity loop; with enc_cpr at most coarse_cpr the
     * controller runs alpha and lambda scaled by coarse_scale and vel_lpf = coarse_vel_lpf_rad_s. */
    uint32_t enc_cpr;              /**< the drives' encoder counts per turn (ODrive cpr), counts/turn (0: unknown, taken
                                        as coarse) */
    uint32_t coarse_cpr;           /**< at most this many counts per turn is coarse, counts/turn (0: no schedule) */
    nsm_real coarse_scale;         /**< factor on alpha and lambda with a coarse encoder, dimensionless, in (0, 1] */
    nsm_real coarse_vel_lpf_rad_s; /**< vel_lpf with a coarse encoder, rad/s (0: vel_lpf unchanged) */
    nsm_real coarse_pll_min_rad_s; /**< the coarse velocity filter only with a drive velocity estimate of at least this
                                        bandwidth, rad/s (a slower estimate filters the quantisation itself, and two
                                        lags in the loop oscillate); 0: always */
    nsm_real drive_vel_bw_rad_s;   /**< the drives' velocity-estimate bandwidth, rad/s: the application's vel_bw
                                        (nsm_app fills it in), 0 unknown */
    /* The early-learning schedule of K_i (docs/design.md, "The early-learning margin"): sigma integrates at
     * ki_early x its rate until the ADALINE carries ki_share of the torque in both joints, then the factor ramps to 1
     * over ki_ramp_s and stays there until nsm_ctrl_reset. The share of joint j is |nn_j| / (|nn_j| + |K_d S_q_j|),
     * both low-passed (1 s). */
    nsm_real ki_early; /**< factor on K_i (on sigma's rate) early in learning, dimensionless, in (0, 1] (1: off) */
    nsm_real ki_share; /**< learned torque share from which the factor ramps to 1, dimensionless, in [0, 1) */
    nsm_real ki_ramp_s; /**< duration of that ramp, s (> 0) */
} nsm_ctrl_config;

/** Largest vel_lpf_rad_s, rad/s (the filter's discrete form is stable for w * dt <= 0.5 at a 1 ms tick). */
#define NSM_VEL_LPF_MAX_RAD_S NSM_R(500.0)

/** Named gain presets. */
typedef enum {
    NSM_PRESET_PAPER_A = 0,  /**< Table 2, first row (figures 3-4, 75% uncertainty) */
    NSM_PRESET_PAPER_B = 1,  /**< Table 2, second row (figures 5-7, 90% uncertainty) */
    NSM_PRESET_TUNED = 2,    /**< this project's tuning for 90% uncertainty over CAN (docs/design.md) */
    NSM_PRESET_ROBUST = 3,   /**< a gentler tuning that stays stable in every loop model tried (docs/design.md) */
    NSM_PRESET_ENVELOPE = 4, /**< the tuned gains plus the online Jacobian-scale estimate, learning through saturation
                                  and a bound on the acceleration weights (docs/design.md, "The envelope preset") */
    NSM_PRESET_COUNT = 5
} nsm_preset;

/** Controller state (caller-allocated). */
typedef struct {
    nsm_ctrl_config cfg;
    int started;                          /**< 0 until the first step after reset (captures S_x(t0)) */
    nsm_acc sd[2];                        /**< S_d, m/s */
    nsm_real inv_l_est[2];                /**< 1/l1h, 1/l2h, 1/m (for the closed-form Jh^-1) */
    nsm_real sd_decay;                    /**< exp(-kappa dt) for the last dt */
    nsm_acc dt_s;                         /**< the last dt, s (accumulator format) */
    uint32_t dt_us;                       /**< dt that sd_decay and dt_s were computed for (0: none yet) */
    nsm_acc sigma[2];                     /**< sliding integral sigma, s */
    nsm_acc w[2][NSM_ADALINE_INPUTS];     /**< ADALINE weights, W(0) = 0; N*m/rad, N*m*s/rad, N*m*s/rad, N*m*s^2/rad */
    nsm_acc theta[NSM_REGRESSOR_PARAMS];  /**< Theorem 1 parameter estimates: kg*m^2 (1-3), N*m (4-5) */
    nsm_acc khat;                         /**< online Jacobian-scale estimate k^, dimensionless (1 at reset) */
    nsm_acc w_lim[2][NSM_ADALINE_INPUTS]; /**< projection bound of each weight (w_max, or wa_max for w_i3), from init */
    nsm_acc theta_g[2]; /**< gravity estimate: amplitudes g1, g2 of the gravity torque, N*m (0 at reset) */
    nsm_real qd_f[2];   /**< filtered joint velocities (vel_lpf_rad_s), rad/s */
    nsm_real qdd_f[2];  /**< the filter's joint-acceleration state, rad/s^2 */
    nsm_real lpf_a;     /**< its velocity gain 2 w dt for the last dt, dimensionless */
    nsm_real lpf_b;     /**< its acceleration gain w^2 dt for the last dt, 1/s */
    int qd_f_valid;     /**< 0 until the filter has its first sample (after restart) */
    nsm_real nn_abs_f[2];   /**< low-passed |nn_j|, the ADALINE's torque, N*m (K_i schedule) */
    nsm_real kdsq_abs_f[2]; /**< low-passed |K_d S_q_j|, the damping term's torque, N*m (K_i schedule) */
    nsm_real share_a;       /**< their filter coefficient dt / 1 s for the last dt, dimensionless */
    nsm_real ki_step;       /**< the ramp's step per control step, (1 - ki_early) dt / ki_ramp_s, dimensionless */
    nsm_real ki_fac;        /**< the K_i schedule's factor, ki_early .. 1, dimensionless (never falls until reset) */
} nsm_ctrl;

/** Joint measurement. */
typedef struct {
    nsm_wvec2 q_rad;   /**< joint angles, q2 relative to link 1 (accumulator format: finer than the encoder) */
    nsm_vec2 qd_rad_s; /**< joint velocities, rad/s */
} nsm_meas;

/** Status flags of a step. */
#define NSM_CTRL_SAT_J1 0x1u    /**< joint 1 torque saturated */
#define NSM_CTRL_SAT_J2 0x2u    /**< joint 2 torque saturated */
#define NSM_CTRL_SINGULAR 0x4u  /**< Jh too close to singular: torque is zero */

/** Outputs and internals of one step (internals for telemetry and tests). */
typedef struct {
    nsm_vec2 tau_Nm;       /**< commanded torque, saturated */
    nsm_vec2 x_m;          /**< X = f(q) */
    nsm_vec2 dx_m;         /**< Delta X = X - X_d */
    nsm_vec2 dxd_m_s;      /**< Delta Xdot */
    nsm_vec2 sx_m_s;       /**< S_x */
    nsm_vec2 se_m_s;       /**< S_e = S_x - S_d */
    nsm_vec2 xr_dot_m_s;   /**< Xr_dot, eq. 12 */
    nsm_vec2 qr_dot_rad_s; /**< qr_dot = Jh^-1 Xr_dot, eq. 18 */
    nsm_vec2 sq_rad_s;     /**< S_q = qdot - qr_dot, eq. 19 */
    nsm_vec2 qdd_cont_rad_s2; /**< qdd_cont, eqs. 14-15, 20 */
    nsm_vec2 nn_Nm;           /**< learned torque: ADALINE output x_i . w_i plus the gravity estimate Y_g theta_g
                                (or Y_r theta for Theorem 1), N*m */
    unsigned flags;        /**< NSM_CTRL_* */
} nsm_ctrl_out;

/** Fill cfg with a named preset (law NSMC, Table 1 geometry, no uncertainty). Returns NSM_ERR_ARG for an unknown preset. */
int nsm_ctrl_preset(nsm_preset p, nsm_ctrl_config *cfg);
/** Name of a preset ("paper-a", "paper-b", "tuned", "robust", "envelope"), or NULL. */
const char *nsm_ctrl_preset_name(nsm_preset p);
/** Check a configuration (positive gains and lengths, finite values); NSM_OK or NSM_ERR_CONFIG. */
int nsm_ctrl_config_check(const nsm_ctrl_config *cfg);
/** The K_i schedule's factor on sigma's rate now, ki_early .. 1 (1 without the schedule), dimensionless. */
nsm_real nsm_ctrl_ki_factor(const nsm_ctrl *c);
/** Whether cfg's encoder is coarse: enc_cpr <= coarse_cpr with the schedule on (coarse_cpr > 0); an unknown encoder
 *  (enc_cpr 0) counts as coarse, the safe gains (the schedule of nsm_ctrl_init applies). */
int nsm_ctrl_encoder_is_coarse(const nsm_ctrl_config *cfg);
/** Initialise the controller with a copy of cfg (with the encoder-resolution schedule applied to the copy: alpha,
 *  lambda, vel_lpf) and reset it; NSM_ERR_CONFIG if cfg is rejected. */
int nsm_ctrl_init(nsm_ctrl *c, const nsm_ctrl_config *cfg);
/** Reset the integrators and learned weights (W(0) = 0, sigma = 0, k^ = 1); the next step is t0. */
void nsm_ctrl_reset(nsm_ctrl *c);
/** Restart the sliding reference (sigma = 0, S_d re-captured at the next step) but keep the learned weights
 *  and k^. */
void nsm_ctrl_restart(nsm_ctrl *c);
/** Compute the dt-dependent constants (dt in s, exp(-kappa dt)) for dt_us; nsm_ctrl_step does it
 *  itself when dt changes, so calling this ahead (at start-up) only moves the cost out of a tick. */
void nsm_ctrl_prepare_dt(nsm_ctrl *c, uint32_t dt_us);
/** One control step over dt_us (> 0): measurement m and reference r in, torques and internals out.
 *  Returns NSM_OK, or NSM_ERR_SINGULAR (torque zero, flags has NSM_CTRL_SINGULAR). */
int nsm_ctrl_step(nsm_ctrl *c, const nsm_meas *m, const nsm_traj_sample *r, uint32_t dt_us, nsm_ctrl_out *out);

/** One step of the gravity settle: hold the joint angles q0_rad (joint-space PD plus the gravity estimate, which
 *  learns); out->tau_Nm is the saturated torque, out->nn_Nm the gravity estimate's torque. Returns NSM_OK. */
int nsm_ctrl_settle_step(nsm_ctrl *c, const nsm_meas *m, const nsm_wvec2 *q0_rad, uint32_t dt_us, nsm_ctrl_out *out);

/** One step of a recovery's joint-space return (docs/design.md, "The recovery's return"): track the joint reference
 *  qr (its x_m, xd_m_s fields carry q_r in rad and qdot_r in rad/s) with the settle's PD gains plus the gravity
 *  estimate, tau = Y_g theta_g - K_p (q - q_r) - K_v (qdot - qdot_r), saturated; no learning, no Jacobian estimate.
 *  out->dx_m is f(q) - f(q_r) with the nominal lengths, m. Returns NSM_OK. */
int nsm_ctrl_joint_step(nsm_ctrl *c, const nsm_meas *m, const nsm_traj_sample *qr, uint32_t dt_us, nsm_ctrl_out *out);

/** Clear the gravity estimate theta_g (nsm_ctrl_reset keeps it: it is learned once, at the start). */
void nsm_ctrl_reset_gravity(nsm_ctrl *c);

#endif /* NSM_CTRL_H */
