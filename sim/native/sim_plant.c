/* sim_plant.c -- see sim_plant.h. Every expression mirrors its Python original (sim/drive.py
 * Drive._run_pll, sim/arm.py Arm.step / Arm._friction_torque) operation by operation; compiled
 * with -ffp-contract=off (no fused multiply-add), so the results are the same doubles. */
#include "sim_plant.h"

#include <math.h>
#include <string.h>

#define SIM_PLL_MAX_SAMPLES 1000000u
#define SIM_ARM_MAX_SUBSTEPS 1000u

/* The PLL loop of sim_pll_run on pos, vel (n samples, n <= SIM_PLL_MAX_SAMPLES). */
static void pll_loop(double *pos_io, double *vel_io, double c0, double dc, double dt, double kp_dt, double ki_dt,
                     double snap, uint32_t n, int quantised)
{
    double pos = *pos_io;
    double vel = *vel_io;
    if (quantised != 0) {
        /* Python: delta = (c0 + i * dc) // 1.0 - pos // 1.0 (x // 1.0 is floor(x) for finite x) */
        for (uint32_t i = 1u; i <= n; i++) {
            pos += dt * vel;
            const double delta = floor(c0 + (double)i * dc) - floor(pos);
            pos += kp_dt * delta;
            vel += ki_dt * delta;
            if (-snap < vel && vel < snap) {
                vel = 0.0;
            }
        }
    } else {
        for (uint32_t i = 1u; i <= n; i++) {
            pos += dt * vel;
            const double delta = c0 + (double)i * dc - pos;
            pos += kp_dt * delta;
            vel += ki_dt * delta;
        }
    }
    *pos_io = pos;
    *vel_io = vel;
}

int sim_pll_run(sim_pll_io *io)
{
    uint32_t n = SIM_PLL_MAX_SAMPLES;
    if (io->n < (double)SIM_PLL_MAX_SAMPLES) {
        n = (io->n > 0.0) ? (uint32_t)io->n : 0u;
    }
    pll_loop(&io->pos, &io->vel, io->c0, io->dc, io->dt, io->kp_dt, io->ki_dt, io->snap, n, io->quantised != 0.0);
    return (isfinite(io->pos) && isfinite(io->vel)) ? 0 : 1;
}

void sim_arm_step(sim_arm_io *io)
{
    const double t1 = io->tau_Nm[0], t2 = io->tau_Nm[1];
    const uint32_t n = (io->substeps < SIM_ARM_MAX_SUBSTEPS) ? io->substeps : SIM_ARM_MAX_SUBSTEPS;
    for (uint32_t k = 0u; k < n; k++) {
        if (io->friction != 0u) {
            /* Arm._friction_torque: the joint velocities now, then the body torques */
            const double w1 = io->get_angular_velocity(io->body1);
            const double w2 = io->get_angular_velocity(io->body2) - w1;
            const double eps = io->coulomb_eps_rad_s;
            const double f1 = -io->viscous_Nm_s_rad[0] * w1 - io->coulomb_Nm[0] * tanh(w1 / eps);
            const double f2 = -io->viscous_Nm_s_rad[1] * w2 - io->coulomb_Nm[1] * tanh(w2 / eps);
            io->set_torque(io->body1, t1 + f1 - t2 - f2);
            io->set_torque(io->body2, t2 + f2);
        } else {
            io->set_torque(io->body1, t1 - t2);
            io->set_torque(io->body2, t2);
        }
        io->space_step(io->space, io->h_s);
    }
    const double a1 = io->get_angle(io->body1);
    const double w1 = io->get_angular_velocity(io->body1);
    io->state[0] = a1;
    io->state[1] = io->get_angle(io->body2) - a1;
    io->state[2] = w1;
    io->state[3] = io->get_angular_velocity(io->body2) - w1;
}

/* 2 * math.pi in Python (sim/drive.py TWO_PI) */
#define SIM_TWO_PI 6.283185307179586
/* the largest float32 (sim/drive.py _F32_MAX) */
#define SIM_F32_MAX 3.4028234663852886e38
/* counts a double holds exactly (beyond it Python's int count and true division differ from doubles) */
#define SIM_EXACT_INT 9007199254740992.0

/* Drive.update's encoder part (Drive._update_encoder, _run_pll, the float32 check) for q [rad], qd
 * [rad/s] at now_s [s]; returns 1 (declined, nothing changed) or 0 (state and frame data updated). */
static uint32_t drive_update(sim_drive_io *d, double q_rad, double qd_rad_s, double now_s)
{
    if (d->enabled == 0u || !isfinite(q_rad) || !isfinite(qd_rad_s)) {
        return 1u;
    }
    const double turns = q_rad / SIM_TWO_PI;
    const int quantised = d->cpr != 0.0;
    double count = 0.0;
    if (quantised != 0) {
        const double x = turns * d->cpr;
        if (!(fabs(x) < SIM_EXACT_INT)) {
            return 1u;
        }
        count = floor(x);
    }
    double pos = d->pll_pos;
    double vel = d->pll_vel;
    if (d->has_last_turns == 0u || d->has_last_s == 0u) {
        /* first sample: lock onto it at rest */
        pos = (quantised != 0) ? count : turns;
        vel = 0.0;
    } else {
        /* Drive._run_pll(last_turns, turns, now_s - last_s) */
        const double span = now_s - d->last_s;
        double n = nearbyint(span * d->pll_rate_hz); /* Python round(): half to even */
        if (n < 1.0) {
            n = 1.0;
        }
        if (!(n <= (double)SIM_PLL_MAX_SAMPLES)) {
            return 1u;
        }
        const double dt = span / n;
        const double kp_dt = d->kp_1_s * dt;
        const double ki_dt = d->ki_1_s2 * dt;
        const double t0 = d->last_turns;
        double c0 = t0;
        double dc = (turns - t0) / n;
        if (quantised != 0) {
            c0 = t0 * d->cpr;
            dc = (turns - t0) * d->cpr / n;
        }
        pll_loop(&pos, &vel, c0, dc, dt, kp_dt, ki_dt, 0.5 * ki_dt, (uint32_t)n, quantised);
    }
    const double pos_est = pos * d->scale;
    const double vel_est = vel * d->scale;
    if (!(fabs(pos_est) <= SIM_F32_MAX && fabs(vel_est) <= SIM_F32_MAX)) {
        return 1u;
    }
    if (quantised != 0) {
        d->count = (int64_t)count;
        d->has_count = 1u;
    }
    d->last_turns = turns;
    d->last_s = now_s;
    d->has_last_turns = 1u;
    d->has_last_s = 1u;
    d->pll_pos = pos;
    d->pll_vel = vel;
    d->pos_est_turns = pos_est;
    d->vel_est_turns_s = vel_est;
    /* struct.pack("<ff", ...): the doubles rounded to float32 (within range: checked above) */
    const float f[2] = {(float)pos_est, (float)vel_est};
    memcpy(d->enc_data, f, sizeof d->enc_data);
    d->enc_valid = 1u;
    return 0u;
}

uint32_t sim_plant_step(sim_plant_io *io)
{
    uint32_t declined = 0u;
    for (uint32_t j = 0u; j < 2u; j++) {
        declined |= drive_update(&io->drive[j], io->q_rad[j], io->qd_rad_s[j], io->now_s) << j;
    }
    if (declined == 0u && io->step_arm != 0u && io->arm != NULL) {
        io->arm->tau_Nm[0] = io->tau_Nm[0];
        io->arm->tau_Nm[1] = io->tau_Nm[1];
        io->arm->h_s = io->h_s;
        io->arm->substeps = io->substeps;
        sim_arm_step(io->arm);
    }
    return declined;
}

uint32_t sim_plant_io_size(void) { return (uint32_t)sizeof(sim_plant_io); }
