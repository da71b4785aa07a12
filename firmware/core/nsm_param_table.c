/* The one parameter table (see nsm_param_table.h). Integer-only apart from the float/double data. */
#include "nsm_param_table.h"

#include <string.h>

#include "nsm_ctrl.h"
#include "nsm_scalar.h"

#define OFF(member) offsetof(nsm_app_config, member)
#define REAL(n, u, h, m, lo, hi, open, g)                                                                              \
    {                                                                                                                  \
        n, u, h, NSM_PARAM_REAL, OFF(m), 1.0, lo, hi, open, 0, g, 1u                                                   \
    }
#define U32(n, u, h, m, sc, lo, hi, open, integ)                                                                       \
    {                                                                                                                  \
        n, u, h, NSM_PARAM_U32, OFF(m), sc, lo, hi, open, integ, 0, (uint32_t)(sc)                                     \
    }

/* The order is the parameter id of the board protocol (Board_Request.Param_Id), the order of
 * nsm_params.v, of enumeration and of --help-params: append new keys, never reorder. */
static const nsm_param_def defs[] = {
    {"preset", "1",
     "gain preset: 0 paper-a, 1 paper-b, 2 tuned, 3 robust, 4 envelope (reloads every gain and limit; "
     "keeps law, l*_est)",
     NSM_PARAM_PRESET, OFF(preset), 1.0, 0, NSM_PRESET_COUNT - 1, 0, 1, 0, 1u},
    {"law", "1", "control law: 0 nsmc, 1 adaptive, 2 pd, 3 jt_pd", NSM_PARAM_LAW, OFF(ctrl.law), 1.0, 0, 3, 0, 1, 0,
     1u},
    REAL("kd1", "N*m*s/rad", "K_d, joint 1 damping on S_q", ctrl.kd[0], 0, 1e4, 0, 1),
    REAL("kd2", "N*m*s/rad", "K_d, joint 2 damping on S_q", ctrl.kd[1], 0, 1e4, 0, 1),
    REAL("alpha1", "1/s", "alpha, x position gain in S_x", ctrl.alpha[0], 0, 1e3, 0, 1),
    REAL("alpha2", "1/s", "alpha, y position gain in S_x", ctrl.alpha[1], 0, 1e3, 0, 1),
    REAL("ki1", "m/s^2", "K_i, x sliding-integral gain", ctrl.ki[0], 0, 1e3, 0, 1),
    REAL("ki2", "m/s^2", "K_i, y sliding-integral gain", ctrl.ki[1], 0, 1e3, 0, 1),
    REAL("kappa", "1/s", "kappa, decay rate of S_d", ctrl.kappa, 0, 1e3, 0, 1),
    REAL("gamma", "1", "Gamma, ADALINE learning rate", ctrl.gamma, 0, 1e4, 0, 1),
    REAL("gamma_norm", "1/unit^2", "mu of the normalised ADALINE update (1 + mu |x|^2), 0 = eq. 26 as printed",
         ctrl.gamma_norm, 0, 1e4, 0, 1),
    REAL("lambda", "s/m", "lambda, slope of tanh(lambda S_e)", ctrl.lambda, 0, 1e4, 1, 1),
    {"sigma_smooth", "1", "0: sigma' = sgn(S_e) (paper), 1: tanh(lambda S_e)", NSM_PARAM_INT, OFF(ctrl.sigma_smooth),
     1.0, 0, 1, 0, 1, 1, 1u},
    {"est_scale", "1", "estimated link lengths = scale * nominal (0.5, 0.35 m), e.g. 0.1 or 1.9", NSM_PARAM_EST_SCALE,
     0, 1.0, 0, 10, 1, 0, 0, 1u},
    REAL("l1_est", "m", "estimated length of link 1 (Jacobian estimate)", ctrl.geom_est.l1_m, 0, 10, 1, 0),
    REAL("l2_est", "m", "estimated length of link 2 (Jacobian estimate)", ctrl.geom_est.l2_m, 0, 10, 1, 0),
    REAL("tau_max1", "N*m", "torque limit, joint 1", ctrl.tau_max_Nm[0], 0, 1000, 1, 1),
    REAL("tau_max2", "N*m", "torque limit, joint 2", ctrl.tau_max_Nm[1], 0, 1000, 1, 1),
    REAL("sin_q2_min", "1", "singularity guard on |sin q2| of the estimated Jacobian", ctrl.sin_q2_min, 0, 0.99, 1, 1),
    REAL("w_max", "1", "box bound on each ADALINE weight", ctrl.w_max, 0, 3e4, 1, 1),
    REAL("sigma_max", "s", "bound on each component of sigma", ctrl.sigma_max_s, 0, 3e4, 1, 1),
    REAL("gamma_theta", "1", "Theorem 1 (law 1): regressor adaptation gain", ctrl.gamma_theta, 0, 1e4, 0, 1),
    REAL("theta_max", "1", "Theorem 1 (law 1): bound on each parameter estimate", ctrl.theta_max, 0, 3e4, 1, 1),
    REAL("kp_jt1", "N/m", "JT-PD (law 3): x stiffness", ctrl.kp_jt[0], 0, 3e4, 0, 1),
    REAL("kp_jt2", "N/m", "JT-PD (law 3): y stiffness", ctrl.kp_jt[1], 0, 3e4, 0, 1),
    REAL("kv_jt1", "N*s/m", "JT-PD (law 3): x damping", ctrl.kv_jt[0], 0, 3e4, 0, 1),
    REAL("kv_jt2", "N*s/m", "JT-PD (law 3): y damping", ctrl.kv_jt[1], 0, 3e4, 0, 1),
    REAL("khat_rate", "1/s", "rate of the online Jacobian-scale estimate k^ (0 = off: the paper's law)", ctrl.khat_rate,
         0, 100, 0, 1),
    REAL("khat_min", "1", "lower bound of k^", ctrl.khat_min, 0, 100, 1, 1),
    REAL("khat_max", "1", "upper bound of k^", ctrl.khat_max, 0, 100, 1, 1),
    {"learn_in_sat", "1", "1: the ADALINE keeps learning while a torque saturates (sigma, k^ frozen)", NSM_PARAM_INT,
     OFF(ctrl.learn_in_sat), 1.0, 0, 1, 0, 1, 1, 1u},
    REAL("wa_max1", "N*m*s^2/rad", "bound on |w_13|, the qdd_cont weight of joint 1 (0 = w_max)", ctrl.wa_max[0], 0,
         3e4, 0, 1),
    REAL("wa_max2", "N*m*s^2/rad", "bound on |w_23|, the qdd_cont weight of joint 2 (0 = w_max)", ctrl.wa_max[1], 0,
         3e4, 0, 1),
    {"adaline_x0", "1", "the ADALINE's first input: 0 q_i (eq. 23), 1 cos q1 / cos(q1 + q2) (gravity shape)",
     NSM_PARAM_INT, OFF(ctrl.adaline_x0), 1.0, 0, 1, 0, 1, 1, 1u},
    REAL("offset_x", "m", "approach target = path start + offset, x", start_offset_m.v[0], -1, 1, 0, 0),
    REAL("offset_y", "m", "approach target = path start + offset, y", start_offset_m.v[1], -1, 1, 0, 0),
    U32("approach_s", "s", "approach move duration", approach_us, 1e6, 0, 3600, 1, 0),
    U32("hold_s", "s", "hold before tracking (0 = none)", hold_us, 1e6, 0, 3600, 0, 0),
    U32("laps", "1", "path periods tracked before STOPPED (0 = forever)", laps, 1.0, 0, 1e6, 0, 1),
    {"reset_weights", "1", "1: W = 0 at tracking start, 0: keep the weights learned in the approach", NSM_PARAM_INT,
     OFF(reset_weights_at_tracking), 1.0, 0, 1, 0, 1, 0, 1u},
    U32("tick_us", "us", "tick period = controller dt (the Linux port's timer period)", tick_us, 1.0, 100, 1e5, 0, 1),
    U32("feedback_timeout_ticks", "ticks", "encoder sample older than this faults (FEEDBACK_TIMEOUT)",
        feedback_timeout_ticks, 1.0, 1, 1e6, 0, 1),
    U32("feedback_hold_ticks", "ticks", "sample age up to which the last torque is re-sent (< feedback_timeout)",
        feedback_hold_ticks, 1.0, 0, 1e6, 0, 1),
    U32("heartbeat_timeout_ticks", "ticks", "heartbeat older than this faults while enabled", heartbeat_timeout_ticks,
        1.0, 1, 1e6, 0, 1),
    U32("enable_timeout_ticks", "ticks", "closed loop not reached within this faults (ENABLE_TIMEOUT)",
        enable_timeout_ticks, 1.0, 1, 1e6, 0, 1),
    U32("status_period_ticks", "ticks", "Board_Status period", status_period_ticks, 1.0, 1, 1e6, 0, 1),
    U32("telemetry_period_ticks", "ticks", "Board_Telemetry period", telemetry_period_ticks, 1.0, 1, 1e6, 0, 1),
    REAL("q1_min", "rad", "joint 1 lower limit (JOINT_LIMIT fault)", q_min_rad[0], -10, 10, 0, 0),
    REAL("q1_max", "rad", "joint 1 upper limit", q_max_rad[0], -10, 10, 0, 0),
    REAL("q2_min", "rad", "joint 2 lower limit (relative to link 1)", q_min_rad[1], -10, 10, 0, 0),
    REAL("q2_max", "rad", "joint 2 upper limit", q_max_rad[1], -10, 10, 0, 0),
    REAL("r_min", "m", "workspace: smallest |X| of the end effector (WORKSPACE_LIMIT fault)", r_min_m, 0, 2, 0, 0),
    REAL("r_max", "m", "workspace: largest |X| of the end effector", r_max_m, 0, 2, 1, 0),
    REAL("max_jump", "rad", "plausibility: largest |dq - qd dt| between consecutive samples (BAD_MEASUREMENT)",
         max_jump_rad, 0, 1, 1, 0),
    REAL("qd_max", "rad/s", "speed limit: largest joint speed (OVERSPEED fault)", qd_max_rad_s, 0, 1000, 1, 0),
    REAL("track_err_max", "m", "supervisor: largest |X - X_d| (TRACKING_ERROR after track_err_ticks; 0 = off)",
         track_err_max_m, 0, 10, 0, 0),
    U32("track_err_ticks", "ticks", "supervisor: steps in a row above track_err_max before TRACKING_ERROR",
        track_err_ticks, 1.0, 0, 1e6, 0, 1),
    REAL("max_dqd", "rad/s", "plausibility: largest speed change between consecutive samples (BAD_MEASUREMENT)",
         max_dqd_rad_s, 0, 1000, 1, 0),
    REAL("vel_bw", "rad/s", "bandwidth of the drives' velocity estimate (PLL): the order check allows for its lag",
         vel_est_bw_rad_s, 0, 1e6, 1, 0),
    U32("mon_settle_ticks", "ticks", "loop monitor: tracking ticks before its checks arm", mon.settle_ticks, 1.0, 0,
        1e7, 0, 1),
    REAL("mon_tau", "s", "loop monitor: time constant of its filters", mon.tau_s, 0, 100, 1, 0),
    REAL("sat_duty_max", "1", "loop monitor: largest filtered torque-saturation duty (TORQUE_SATURATION; 0 = off)",
         mon.sat_duty_max, 0, 1, 0, 0),
    REAL("osc_hp_hz", "Hz", "loop monitor: corner of the torque high-pass (the oscillation band)", mon.osc_hp_hz, 0,
         499, 1, 0),
    REAL("osc_max_frac", "1", "loop monitor: largest high-band torque RMS / torque limit (OSCILLATION; 0 = off)",
         mon.osc_max_frac, 0, 10, 0, 0),
    REAL("div_ratio", "1", "loop monitor: largest error / converged error (TRACKING_DIVERGED; 0 = off)", mon.div_ratio,
         0, 1e4, 0, 0),
    REAL("div_floor", "m", "loop monitor: the divergence threshold is never below this", mon.div_floor_m, 0, 10, 0, 0),
    REAL("gamma_g", "N*m/rad", "rate of the gravity estimate while tracking, theta_g' = -gamma_g Y_g^T S_q (0 = off)",
         ctrl.gamma_g, 0, 1e4, 0, 1),
    REAL("g_max1", "N*m", "bound on |theta_g1|, the link-1 gravity amplitude", ctrl.g_max_Nm[0], 0, 1e3, 0, 1),
    REAL("g_max2", "N*m", "bound on |theta_g2|, the link-2 gravity amplitude", ctrl.g_max_Nm[1], 0, 1e3, 0, 1),
    REAL("settle_s", "s", "gravity settle: joint hold learning theta_g at the approach start (0 = none)", ctrl.settle_s,
         0, 30, 0, 1),
    REAL("settle_kp1", "N*m/rad", "gravity settle: joint 1 stiffness", ctrl.settle_kp[0], 0, 1e5, 0, 1),
    REAL("settle_kp2", "N*m/rad", "gravity settle: joint 2 stiffness", ctrl.settle_kp[1], 0, 1e5, 0, 1),
    REAL("settle_kv1", "N*m*s/rad", "gravity settle: joint 1 damping", ctrl.settle_kv[0], 0, 1e4, 0, 1),
    REAL("settle_kv2", "N*m*s/rad", "gravity settle: joint 2 damping", ctrl.settle_kv[1], 0, 1e4, 0, 1),
    REAL("settle_lambda", "1/s", "gravity settle: angle-error weight of the learning signal", ctrl.settle_lambda, 0,
         1e3, 0, 1),
    REAL("settle_rate", "N*m/rad", "gravity settle: learning rate of theta_g", ctrl.settle_rate, 0, 1e5, 0, 1),
    REAL("vel_lpf", "rad/s", "bandwidth of a second-order tracking filter on the joint velocities (0 = off)",
         ctrl.vel_lpf_rad_s, 0, 500, 0, 1),
    /* the user path (nsm_path.h): path_type 0 keeps the configured one (the paper's circle) */
    U32("path_type", "1", "user path: 0 the paper's circle, 1 circle, 2 line, 3 point-to-point (quintic), 4 hold",
        user_path.type, 1.0, 0, 4, 0, 1),
    REAL("path_ax", "m", "path: circle centre, line / p2p start, hold point, x", user_path.a_m.v[0], -1, 1, 0, 0),
    REAL("path_ay", "m", "path: circle centre, line / p2p start, hold point, y", user_path.a_m.v[1], -1, 1, 0, 0),
    REAL("path_bx", "m", "path: line / p2p end, x", user_path.b_m.v[0], -1, 1, 0, 0),
    REAL("path_by", "m", "path: line / p2p end, y", user_path.b_m.v[1], -1, 1, 0, 0),
    REAL("path_radius", "m", "path: circle radius", user_path.radius_m, 0, 1, 0, 0),
    REAL("path_phase0", "rad", "path: circle phase at the start (0 = +x of the centre)", user_path.phase0_rad, -7, 7, 0,
         0),
    {"path_dir", "1", "path: circle direction, 1 (or 0) counter-clockwise, -1 clockwise", NSM_PARAM_INT,
     OFF(user_path.dir), 1.0, -1, 1, 0, 1, 0, 1u},
    U32("path_period_s", "s", "path: circle lap time, hold duration", user_path.period_us, 1e6, 0, 3600, 0, 0),
    REAL("path_v_max", "m/s", "path: line / p2p speed limit", user_path.v_max_m_s, 0, 10, 0, 0),
    REAL("path_a_max", "m/s^2", "path: line / p2p acceleration limit", user_path.a_max_m_s2, 0, 100, 0, 0),
    {"autostart", "1", "1: run as soon as both drives are ready, 0: wait for a start request (board protocol)",
     NSM_PARAM_INT, OFF(autostart), 1.0, 0, 1, 0, 1, 0, 1u},
    U32("enc_cpr", "1", "the drives' encoder counts per turn (0 = unknown: the coarse gains, as at most coarse_cpr)",
        ctrl.enc_cpr, 1.0, 0, 2147483647.0, 0, 1),
    {"coarse_cpr", "1", "encoder schedule: at most this many counts per turn is a coarse encoder (0 = no schedule)",
     NSM_PARAM_U32, OFF(ctrl.coarse_cpr), 1.0, 0, 2147483647.0, 0, 1, 1, 1u},
    REAL("coarse_scale", "1", "encoder schedule: factor on alpha and lambda with a coarse encoder", ctrl.coarse_scale,
         0, 1, 1, 1),
    REAL("coarse_vel_lpf", "rad/s", "encoder schedule: vel_lpf with a coarse encoder (0 = vel_lpf unchanged)",
         ctrl.coarse_vel_lpf_rad_s, 0, 500, 0, 1),
    REAL("coarse_pll_min", "rad/s",
         "encoder schedule: its velocity filter only with a drive estimate (vel_bw) of at least this (0 = always)",
         ctrl.coarse_pll_min_rad_s, 0, 1e6, 0, 1),
    REAL("ki_early", "1", "K_i schedule: factor on sigma's rate early in learning (1 = off)", ctrl.ki_early, 0, 1, 1,
         1),
    REAL("ki_share", "1", "K_i schedule: learned torque share (both joints) from which K_i ramps to full",
         ctrl.ki_share, 0, 1, 0, 1),
    REAL("ki_ramp_s", "s", "K_i schedule: duration of the ramp from ki_early to full K_i", ctrl.ki_ramp_s, 0, 3600,
         1, 1),
};
_Static_assert(sizeof(int) == sizeof(int32_t), "NSM_PARAM_INT fields of int32_t (path_dir)");

_Static_assert(sizeof defs / sizeof defs[0] == NSM_PARAM_COUNT, "NSM_PARAM_COUNT must match the table");

const nsm_param_def *nsm_param_def_at(int i) { return (i >= 0 && i < NSM_PARAM_COUNT) ? &defs[i] : NULL; }

int nsm_param_find(const char *name)
{
    int i;
    if (name == NULL) return -1;
    for (i = 0; i < NSM_PARAM_COUNT; i++) {
        if (strcmp(defs[i].name, name) == 0) return i;
    }
    return -1;
}

/* ---- IEEE-754 by integer arithmetic (both builds) ---- */

#define F32_EXP(b) (((b) >> 23) & 0xFFu)
#define F32_MANT(b) ((b)&0x7FFFFFu)

/* A float's bits widened to a double's bits (exact); finite inputs only. */
static uint64_t f32_to_f64_bits(uint32_t b)
{
    uint64_t sign = (uint64_t)(b >> 31) << 63;
    uint32_t e = F32_EXP(b);
    uint64_t m = F32_MANT(b);
    if (e == 0u) {
        int k = 0;
        if (m == 0u) return sign;
        while ((m & 0x800000u) == 0u && k < 24) { /* subnormal: normalise, at most 23 steps */
            m <<= 1;
            k++;
        }
        m &= 0x7FFFFFu;
        return sign | ((uint64_t)(1023 - 126 - k) << 52) | (m << 29);
    }
    return sign | ((uint64_t)(e - 127u + 1023u) << 52) | (m << 29);
}

/* Monotonic key of a double's bits: a < b as doubles iff key(a) < key(b) (no NaN). */
static uint64_t f64_key(uint64_t b) { return (b >> 63) != 0u ? ~b : b | ((uint64_t)1 << 63); }

static uint64_t double_bits(const double *d)
{
    uint64_t b;
    memcpy(&b, d, sizeof b);
    return b;
}

/* |value| * scale rounded to an integer, for a finite value of at most 2^24 (after the range check);
 * *integral = 1 if value itself is an integer. */
static uint64_t f32_scaled(uint32_t b, uint32_t scale, int *integral)
{
    uint32_t e = F32_EXP(b);
    uint64_t m = F32_MANT(b);
    int sh;
    uint64_t prod;
    if (e == 0u) { /* zero or subnormal: below any resolution */
        *integral = m == 0u;
        return 0u;
    }
    m |= 0x800000u;
    sh = 150 - (int)e; /* value = m * 2^-sh */
    if (sh <= 0) {
        *integral = 1;
        return sh < -8 ? UINT64_MAX : (m * scale) << (unsigned)(-sh);
    }
    *integral = sh < 24 ? (m & (((uint64_t)1 << (unsigned)sh) - 1u)) == 0u : 0;
    if (sh >= 63) return 0u;
    prod = m * (uint64_t)scale;
    return (prod + ((uint64_t)1 << (unsigned)(sh - 1))) >> (unsigned)sh;
}

/* num / den (den > 0) as float bits, rounded (to nearest, ties up). */
static uint32_t ratio_to_f32(uint64_t num, uint32_t den)
{
    int exp2 = 0;
    uint64_t q;
    if (num == 0u) return 0u;
    while (num < ((uint64_t)den << 25) && exp2 > -64) { /* at least 25 significant bits in q */
        num <<= 1;
        exp2--;
    }
    q = num / den;
    while (q >= ((uint64_t)1 << 25)) { /* bounded: q < 2^64 */
        q >>= 1;
        exp2++;
    }
    q = (q + 1u) >> 1; /* 24 bits, rounded */
    exp2++;
    if (q >= ((uint64_t)1 << 24)) {
        q >>= 1;
        exp2++;
    }
    return ((uint32_t)(exp2 + 23 + 127) << 23) | ((uint32_t)q & 0x7FFFFFu);
}

int nsm_param_check_f32(int i, uint32_t b)
{
    const nsm_param_def *d = nsm_param_def_at(i);
    uint64_t v, lo, hi;
    int integral = 0;
    if (d == NULL) return NSM_PARAM_ERR_ID;
    if (F32_EXP(b) == 0xFFu) return NSM_PARAM_ERR_RANGE; /* Inf, NaN */
    if ((b & 0x7FFFFFFFu) == 0u) b = 0u;                 /* -0 is 0 */
    v = f64_key(f32_to_f64_bits(b));
    lo = f64_key(double_bits(&d->lo));
    hi = f64_key(double_bits(&d->hi));
    if ((d->lo_open ? v <= lo : v < lo) || v > hi) return NSM_PARAM_ERR_RANGE;
    if ((b & 0x7FFFFFFFu) == 0u) return NSM_PARAM_OK;
    if (d->kind != NSM_PARAM_REAL && d->kind != NSM_PARAM_EST_SCALE) {
        uint64_t u = f32_scaled(b & 0x7FFFFFFFu, d->scale_u, &integral);
        if (d->integer && !integral) return NSM_PARAM_ERR_RANGE;
        if (u == 0u || u > UINT32_MAX) return NSM_PARAM_ERR_RANGE; /* below the resolution / too large */
    } else {
        int ok = 1;
        nsm_real r = nsm_from_f32_bits(b, &ok);
        /* below nsm_real's resolution (REAL; est_scale's product is checked with the whole configuration) */
        if (!ok || (r == 0 && d->kind == NSM_PARAM_REAL)) return NSM_PARAM_ERR_RANGE;
    }
    return NSM_PARAM_OK;
}

static void *field(nsm_app_config *cfg, const nsm_param_def *d) { return (char *)cfg + d->off; }

static size_t field_size(const nsm_param_def *d)
{
    switch (d->kind) {
    case NSM_PARAM_REAL: return sizeof(nsm_real);
    case NSM_PARAM_U32: return sizeof(uint32_t);
    case NSM_PARAM_INT: return sizeof(int);
    case NSM_PARAM_LAW: return sizeof(nsm_law);
    case NSM_PARAM_PRESET:
    case NSM_PARAM_EST_SCALE:
    default: return 0u;
    }
}

int nsm_param_write_f32(nsm_app_config *cfg, int i, uint32_t b)
{
    const nsm_param_def *d = nsm_param_def_at(i);
    int rc = nsm_param_check_f32(i, b);
    int ok = 1;
    int integral = 0;
    uint32_t u;
    nsm_real r;
    if (cfg == NULL) return NSM_PARAM_ERR_ID;
    if (rc != NSM_PARAM_OK) return rc;
    if ((b & 0x7FFFFFFFu) == 0u) b = 0u;
    u = (uint32_t)f32_scaled(b & 0x7FFFFFFFu, d->scale_u, &integral); /* integer kinds: lo >= 0 */
    r = nsm_from_f32_bits(b, &ok);
    switch (d->kind) {
    case NSM_PARAM_REAL: *(nsm_real *)field(cfg, d) = r; break;
    case NSM_PARAM_U32: *(uint32_t *)field(cfg, d) = u; break;
    case NSM_PARAM_INT: *(int *)field(cfg, d) = (b >> 31) != 0u ? -(int)u : (int)u; break; /* path_dir: -1 */
    case NSM_PARAM_LAW: *(nsm_law *)field(cfg, d) = (nsm_law)u; break;
    case NSM_PARAM_PRESET: {
        nsm_app_config tmp;
        int k;
        nsm_app_default_config(&tmp);
        if (nsm_ctrl_preset((nsm_preset)u, &tmp.ctrl) != NSM_OK) return NSM_PARAM_ERR_RANGE;
        for (k = 0; k < NSM_PARAM_COUNT; k++) {
            if (defs[k].gain) memcpy(field(cfg, &defs[k]), field(&tmp, &defs[k]), field_size(&defs[k]));
        }
        cfg->preset = u;
        break;
    }
    case NSM_PARAM_EST_SCALE:
        cfg->ctrl.geom_est.l1_m = nsm_mul(r, cfg->ctrl.geom_nominal.l1_m);
        cfg->ctrl.geom_est.l2_m = nsm_mul(r, cfg->ctrl.geom_nominal.l2_m);
        break;
    default: return NSM_PARAM_ERR_ID;
    }
    return NSM_PARAM_OK;
}

int nsm_param_read_f32(const nsm_app_config *cfg, int i, uint32_t *value_bits)
{
    const nsm_param_def *d = nsm_param_def_at(i);
    const void *f;
    uint32_t b = 0u;
    if (d == NULL || cfg == NULL || value_bits == NULL) return NSM_PARAM_ERR_ID;
    f = (const char *)cfg + d->off;
    switch (d->kind) {
    case NSM_PARAM_REAL: b = nsm_to_f32_bits(*(const nsm_real *)f); break;
    case NSM_PARAM_U32: b = ratio_to_f32(*(const uint32_t *)f, d->scale_u); break;
    case NSM_PARAM_INT: { /* signed (path_dir: -1): magnitude, then the sign bit */
        int v = *(const int *)f;
        uint32_t mag = v < 0 ? 0u - (uint32_t)v : (uint32_t)v;
        b = ratio_to_f32(mag, 1u) | (v < 0 ? 0x80000000u : 0u);
        break;
    }
    case NSM_PARAM_LAW: b = ratio_to_f32((uint64_t) * (const nsm_law *)f, 1u); break;
    case NSM_PARAM_PRESET: b = ratio_to_f32(*(const uint32_t *)f, 1u); break;
    case NSM_PARAM_EST_SCALE:
    default: b = 0u; break;
    }
    *value_bits = b;
    return NSM_PARAM_OK;
}

int nsm_param_get_word(const nsm_app_config *cfg, int i, uint32_t *word)
{
    const nsm_param_def *d = nsm_param_def_at(i);
    const void *f;
    if (d == NULL || cfg == NULL || word == NULL) return NSM_PARAM_ERR_ID;
    f = (const char *)cfg + d->off;
    switch (d->kind) {
    case NSM_PARAM_REAL: return nsm_param_read_f32(cfg, i, word);
    case NSM_PARAM_U32:
    case NSM_PARAM_PRESET: *word = *(const uint32_t *)f; break;
    case NSM_PARAM_INT: *word = (uint32_t) * (const int *)f; break;
    case NSM_PARAM_LAW: *word = (uint32_t) * (const nsm_law *)f; break;
    case NSM_PARAM_EST_SCALE:
    default: *word = 0u; break;
    }
    return NSM_PARAM_OK;
}

int nsm_param_set_word(nsm_app_config *cfg, int i, uint32_t word)
{
    const nsm_param_def *d = nsm_param_def_at(i);
    void *f;
    uint32_t b = 0u;
    if (d == NULL || cfg == NULL) return NSM_PARAM_ERR_ID;
    f = field(cfg, d);
    switch (d->kind) {
    case NSM_PARAM_REAL: return nsm_param_write_f32(cfg, i, word);
    case NSM_PARAM_U32:
    case NSM_PARAM_PRESET: *(uint32_t *)f = word; break;
    case NSM_PARAM_INT: *(int *)f = (int)(int32_t)word; break;
    case NSM_PARAM_LAW: *(nsm_law *)f = (nsm_law)word; break;
    case NSM_PARAM_EST_SCALE:
    default: return NSM_PARAM_OK;
    }
    /* the integer's value in the table's unit, checked as a SET would check it */
    (void)nsm_param_read_f32(cfg, i, &b);
    return nsm_param_check_f32(i, b);
}
