/**
 * @file arm_model.h
 * Test support: an analytic Euler-Lagrange model of the paper's 2-link arm
 * (Table 1) in double precision, integrated with RK4. Independent of the
 * firmware (it shares no code with it), used as the plant of the Unity
 * closed-loop tests.
 */
#ifndef ARM_MODEL_H
#define ARM_MODEL_H

/** Arm parameters (SI units); arm_model_table1() fills the paper's Table 1. */
typedef struct {
    double m1_kg, m2_kg, l1_m, l2_m, lc1_m, lc2_m, i1_kgm2, i2_kgm2;
    double g_m_s2;        /**< 0 for a horizontal plane, 9.81 for a vertical one (gravity along -y) */
    double visc_Nms[2];   /**< viscous friction per joint, N*m*s/rad */
    double payload_kg;    /**< point mass at the end effector */
} arm_params;

/** State: joint angles (rad; q2 relative to link 1) and velocities (rad/s). */
typedef struct {
    double q[2], qd[2];
} arm_state;

/** Table 1 of the paper, horizontal plane, no friction, no payload. */
void arm_model_table1(arm_params *p);
/** Inertia matrix H(q) (kg m^2), Coriolis vector C(q,qd) qd and gravity g(q) (N m). */
void arm_model_terms(const arm_params *p, const double q[2], const double qd[2], double h[2][2], double cqd[2],
                     double g[2]);
/** Advance the state by dt (s) with constant torque tau (N m), using n RK4 substeps. */
void arm_model_step(const arm_params *p, arm_state *s, const double tau[2], double dt_s, int n);
/** End-effector position (m) from the true link lengths. */
void arm_model_fk(const arm_params *p, const double q[2], double x[2]);
/** Joint angles (elbow-down, q2 > 0) that put the end effector at x (m); returns 0 if unreachable. */
int arm_model_ik(const arm_params *p, const double x[2], double q[2]);
/** Total energy (J). */
double arm_model_energy(const arm_params *p, const arm_state *s);

#endif /* ARM_MODEL_H */
