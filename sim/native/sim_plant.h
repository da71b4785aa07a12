/* sim_plant.h -- native kernels of the Python plant (sim/): the drives' encoder PLL and the arm's
 * substeps through chipmunk, the hot loops of sim/drive.py and sim/arm.py, with the same double
 * operations in the same order (results bit-identical to the Python code, which stays the
 * reference and the fallback; tests/python/test_sim_native.py compares the two).
 * Loaded by sim/native.py (ctypes); built by `make sim-native` into build/sim/libsim_plant.so.
 * Not firmware: no vendor header, no allocation, bounded loops. */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

#include <stdint.h>

/* One PLL run (sim.drive.Drive._run_pll), all doubles: in and out pos [counts or turns], vel
 * [counts/s or turns/s]; in: c0 (first sample's count or turns), dc (per-sample step), dt [s],
 * kp_dt, ki_dt, snap (zero-velocity snap of the quantised PLL, counts/s), n (samples), quantised
 * (1: ODrive's floor phase detector and snap; 0: the ideal encoder's continuous detector). */
typedef struct {
    double pos, vel, c0, dc, dt, kp_dt, ki_dt, snap, n, quantised;
} sim_pll_io;

/* Advance the PLL of io over io->n (at most 1e6) interpolated samples; returns 0, or 1 if the state is not finite. */
int sim_pll_run(sim_pll_io *io);

/* chipmunk's functions as pymunk's cffi binding exports them (cpFloat is double in pymunk). */
typedef void (*sim_cp_space_step_fn)(void *space, double dt_s);
typedef void (*sim_cp_set_torque_fn)(void *body, double torque_Nm);
typedef double (*sim_cp_get_fn)(const void *body);

/* One arm step (sim.arm.Arm.step after its first substep): set by the caller once, the chipmunk
 * functions and objects, the substep h_s [s], the friction (viscous N*m*s/rad, Coulomb N*m, eps
 * rad/s); per call, in: tau_Nm (joint torques, clamped), substeps; out: state (q1, q2 rad, qd1, qd2 rad/s). */
typedef struct {
    sim_cp_space_step_fn space_step;
    sim_cp_set_torque_fn set_torque;
    sim_cp_get_fn get_angle;
    sim_cp_get_fn get_angular_velocity;
    void *space;
    void *body1;
    void *body2;
    double h_s;
    double viscous_Nm_s_rad[2];
    double coulomb_Nm[2];
    double coulomb_eps_rad_s;
    uint32_t friction;
    uint32_t substeps;
    double tau_Nm[2];
    double state[4];
} sim_arm_io;

/* io->substeps (at most 1000) chipmunk steps of io->h_s with the joint torques and friction set before each; then the state. */
void sim_arm_step(sim_arm_io *io);

/* One drive's encoder and PLL (sim.drive.Drive.update after its watchdog, sim.drive.NativeDrive keeps
 * its attributes here). Set once: cpr (counts per turn; 0: the ideal encoder), scale (PLL units ->
 * turns: 1/cpr or 1), kp_1_s and ki_1_s2 (PLL gains), pll_rate_hz, enabled (0: always declined). State
 * (read and written by both sides): the raw count, the PLL's pos [counts or turns] and vel [per s], the
 * last sample's turns and time [s] (has_*: 0 is Python's None), the estimates [turns, turns/s] and the
 * Get_Encoder_Estimates data packed from them (float32 pos, vel, little-endian; enc_valid: 1 if current). */
typedef struct {
    double cpr, scale, kp_1_s, ki_1_s2, pll_rate_hz;
    double pll_pos, pll_vel, last_turns, last_s, pos_est_turns, vel_est_turns_s;
    int64_t count;
    uint32_t enabled, has_count, has_last_turns, has_last_s, enc_valid;
    uint8_t enc_data[8];
    uint32_t pad;
} sim_drive_io;

/* One plant step of both drives and the arm (sim.plant.Plant.step_1ms's native path). In: the joint
 * angles q_rad [rad], velocities qd_rad_s [rad/s] at now_s [s], the torques tau_Nm [N*m] (clamped), the
 * substep h_s [s] and the substeps for the arm, step_arm (1: step *arm afterwards); set once: arm (NULL: none). */
typedef struct {
    double q_rad[2], qd_rad_s[2], now_s, tau_Nm[2], h_s;
    uint32_t step_arm, substeps;
    sim_arm_io *arm;
    sim_drive_io drive[2];
} sim_plant_io;

/* Both drives' encoder update, then (if step_arm and both updated) the arm step; returns a bit per drive
 * that declined (bit 0: drive 1; nothing of it changed, the caller runs the Python update instead): not
 * enabled, a joint state not finite, a count beyond 2^53, more than 1e6 PLL samples, an estimate beyond
 * float32. With any bit set the arm is not stepped. */
uint32_t sim_plant_step(sim_plant_io *io);

/* sizeof(sim_plant_io) [bytes] (sim/native.py checks its layout against it). */
uint32_t sim_plant_io_size(void);

#endif /* SIM_PLANT_H */
