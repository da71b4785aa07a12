/* Cartesian tracking controllers (see nsm_ctrl.h and docs/design.md). */
#include "nsm_ctrl.h"
#include "nsm_err.h"

#include <stddef.h>

static const char *const preset_names[NSM_PRESET_COUNT] = {"paper-a", "paper-b", "tuned", "robust", "envelope"};

/* Table 1 of the paper: l1 = 0.5 m, l2 = 0.35 m */
#define L1_M NSM_R(0.5)
#define L2_M NSM_R(0.35)

static void preset_common(nsm_ctrl_config *c)
{
    c->law = NSM_LAW_NSMC;
    c->geom_nominal.l1_m = L1_M;
    c->geom_nominal.l2_m = L2_M;
    c->geom_est = c->geom_nominal;
    c->tau_max_Nm[0] = NSM_R(50.0);
    c->tau_max_Nm[1] = NSM_R(20.0);
    c->sin_q2_min = NSM_R(0.05);
    c->w_max = NSM_R(200.0);
    c->sigma_max_s = NSM_R(100.0);
    c->gamma_theta = NSM_R(2.0);
    c->theta_max = NSM_R(100.0);
    c->kp_jt[0] = c->kp_jt[1] = NSM_R(2000.0);
    c->kv_jt[0] = c->kv_jt[1] = NSM_R(100.0);
    c->lambda = NSM_R(100.0);
    c->sigma_smooth = 0;
    c->gamma_norm = 0;
    c->khat_rate = 0;
    c->khat_min = NSM_R(0.05);
    c->khat_max = NSM_R(5.0);
    c->learn_in_sat = 0;
    c->wa_max[0] = c->wa_max[1] = 0;
    c->adaline_x0 = 0;
    c->gamma_g = 0;
    c->g_max_Nm[0] = NSM_R(60.0);
    c->g_max_Nm[1] = NSM_R(20.0);
    c->settle_s = 0;
    c->settle_kp[0] = NSM_R(1000.0);
    c->settle_kp[1] = NSM_R(150.0);
    c->settle_kv[0] = NSM_R(60.0);
    c->settle_kv[1] = NSM_R(8.0);
    c->settle_lambda = NSM_R(10.0);
    c->settle_rate = NSM_R(1000.0);
    c->vel_lpf_rad_s = 0;
    c->enc_cpr = 0;
    c->coarse_cpr = 0;
    c->coarse_scale = NSM_ONE;
    c->coarse_vel_lpf_rad_s = 0;
    c->coarse_pll_min_rad_s = 0;
    c->drive_vel_bw_rad_s = 0;
    c->ki_early = NSM_ONE;
    c->ki_share = NSM_R(0.4);
    c->ki_ramp_s = NSM_R(2.0);
}

static void preset_tuned(nsm_ctrl_config *cfg)
{
    cfg->kd[0] = NSM_R(18.4);
    cfg->kd[1] = NSM_R(1.82);
    cfg->alpha[0] = NSM_R(51.2);
    cfg->alpha[1] = NSM_R(51.2);
    cfg->ki[0] = NSM_R(0.92);
    cfg->ki[1] = NSM_R(0.92);
    cfg->kappa = NSM_R(5.1);
    cfg->gamma = NSM_R(2.5);
    cfg->gamma_norm = NSM_R(0.18);
    cfg->lambda = NSM_R(34.4);
    cfg->sigma_smooth = 1;
}

int nsm_ctrl_preset(nsm_preset p, nsm_ctrl_config *cfg)
{
    if (cfg == NULL) return NSM_ERR_ARG;
    preset_common(cfg);
    switch (p) {
    case NSM_PRESET_PAPER_A: /* Table 2, row 1 */
        cfg->kd[0] = NSM_R(11.0);   cfg->kd[1] = NSM_R(2.2);
        cfg->alpha[0] = NSM_R(6.5); cfg->alpha[1] = NSM_R(2.0);
        cfg->ki[0] = NSM_R(0.01);   cfg->ki[1] = NSM_R(0.01);
        cfg->kappa = NSM_R(10.0);
        cfg->gamma = NSM_R(75.0);
        return NSM_OK;
    case NSM_PRESET_PAPER_B: /* Table 2, row 2 */
        cfg->kd[0] = NSM_R(15.0);   cfg->kd[1] = NSM_R(1.5);
        cfg->alpha[0] = NSM_R(5.0); cfg->alpha[1] = NSM_R(5.0);
        cfg->ki[0] = NSM_R(0.01);   cfg->ki[1] = NSM_R(0.01);
        cfg->kappa = NSM_R(20.0);
        cfg->gamma = NSM_R(100.0);
        return NSM_OK;
    case NSM_PRESET_TUNED: /* docs/design.md, "The tuned preset" (make tune SEARCH=1) */
        preset_tuned(cfg);
        return NSM_OK;
    case NSM_PRESET_ENVELOPE: /* docs/design.md, "The envelope preset"; docs/envelope-analysis.md R1, R3, R4 */
        preset_tuned(cfg);
        cfg->khat_rate = NSM_R(1.0);
        cfg->learn_in_sat = 1;
        cfg->wa_max[0] = NSM_R(4.0);
        cfg->wa_max[1] = NSM_R(0.6);
        cfg->settle_s = NSM_R(1.0);
        /* 2^16 - 2^17 counts: half the Cartesian velocity gains, a 60 rad/s velocity filter (docs/design.md) */
        cfg->coarse_cpr = 131072u;
        cfg->coarse_scale = NSM_R(0.5);
        cfg->coarse_vel_lpf_rad_s = NSM_R(60.0);
        cfg->coarse_pll_min_rad_s = NSM_R(600.0); /* not on top of a 300 rad/s drive PLL (docs/design.md) */
        /* K_i 0.3 until the ADALINE carries 40 % of the torque, then 0.92 within 2 s (docs/design.md) */
        cfg->ki_early = NSM_R(0.33);
        return NSM_OK;
    case NSM_PRESET_ROBUST: /* docs/design.md, "The tuned preset": stable in all loop models */
        cfg->kd[0] = NSM_R(26.3);    cfg->kd[1] = NSM_R(2.18);
        cfg->alpha[0] = NSM_R(57.5); cfg->alpha[1] = NSM_R(57.5);
        cfg->ki[0] = NSM_R(0.67);    cfg->ki[1] = NSM_R(0.67);
        cfg->kappa = NSM_R(3.96);
        cfg->gamma = NSM_R(2.05);
        cfg->gamma_norm = NSM_R(0.14);
        cfg->lambda = NSM_R(46.7);
        cfg->sigma_smooth = 1;
        return NSM_OK;
    case NSM_PRESET_COUNT:
    default:
        return NSM_ERR_ARG;
    }
}

const char *nsm_ctrl_preset_name(nsm_preset p)
{
    return ((unsigned)p < (unsigned)NSM_PRESET_COUNT) ? preset_names[p] : NULL;
}

static int pos(nsm_real x) { return nsm_is_finite(x) && x > 0; }
static int nonneg(nsm_real x) { return nsm_is_finite(x) && x >= 0; }

int nsm_ctrl_config_check(const nsm_ctrl_config *c)
{
    if (c == NULL) return NSM_ERR_ARG;
    if ((unsigned)c->law > (unsigned)NSM_LAW_JT_PD) return NSM_ERR_CONFIG;
    for (int i = 0; i < 2; i++) {
        if (!nonneg(c->kd[i]) || !nonneg(c->alpha[i]) || !nonneg(c->ki[i]) || !pos(c->tau_max_Nm[i]) ||
            !nonneg(c->kp_jt[i]) || !nonneg(c->kv_jt[i])) {
            return NSM_ERR_CONFIG;
        }
    }
    if (!pos(c->geom_nominal.l1_m) || !pos(c->geom_nominal.l2_m) || !pos(c->geom_est.l1_m) ||
        !pos(c->geom_est.l2_m)) {
        return NSM_ERR_CONFIG;
    }
    if (!nonneg(c->kappa) || !nonneg(c->gamma) || !nonneg(c->gamma_norm) || !pos(c->lambda) || !pos(c->sin_q2_min) ||
        !pos(c->w_max) || !pos(c->sigma_max_s) || !nonneg(c->gamma_theta) || !pos(c->theta_max)) {
        return NSM_ERR_CONFIG;
    }
    if (c->sin_q2_min >= NSM_ONE) return NSM_ERR_CONFIG;
    if (!nonneg(c->khat_rate) || !pos(c->khat_min) || !pos(c->khat_max) || c->khat_max < c->khat_min ||
        !nonneg(c->wa_max[0]) || !nonneg(c->wa_max[1]) || (unsigned)c->learn_in_sat > 1u ||
        (unsigned)c->adaline_x0 > 1u || !nonneg(c->gamma_g) || !nonneg(c->g_max_Nm[0]) || !nonneg(c->g_max_Nm[1])) {
        return NSM_ERR_CONFIG;
    }
    if (!nonneg(c->settle_s) || !nonneg(c->settle_kp[0]) || !nonneg(c->settle_kp[1]) || !nonneg(c->settle_kv[0]) ||
        !nonneg(c->settle_kv[1]) || !nonneg(c->settle_lambda) || !nonneg(c->settle_rate) || !nonneg(c->vel_lpf_rad_s) ||
        c->vel_lpf_rad_s > NSM_VEL_LPF_MAX_RAD_S) {
        return NSM_ERR_CONFIG;
    }
    if (!pos(c->coarse_scale) || c->coarse_scale > NSM_ONE || !nonneg(c->coarse_vel_lpf_rad_s) ||
        c->coarse_vel_lpf_rad_s > NSM_VEL_LPF_MAX_RAD_S) {
        return NSM_ERR_CONFIG;
    }
    if (!nonneg(c->coarse_pll_min_rad_s) || !nonneg(c->drive_vel_bw_rad_s)) return NSM_ERR_CONFIG;
    if (!pos(c->ki_early) || c->ki_early > NSM_ONE || !nonneg(c->ki_share) || c->ki_share >= NSM_ONE ||
        !pos(c->ki_ramp_s)) {
        return NSM_ERR_CONFIG;
    }
    return NSM_OK;
}

void nsm_ctrl_restart(nsm_ctrl *c)
{
    c->started = 0;
    c->qd_f_valid = 0;
    for (int i = 0; i < 2; i++) {
        c->sd[i] = 0;
        c->sigma[i] = 0;
    }
}

void nsm_ctrl_reset(nsm_ctrl *c)
{
    nsm_ctrl_restart(c);
    for (int i = 0; i < 2; i++) {
        for (int k = 0; k < NSM_ADALINE_INPUTS; k++) c->w[i][k] = 0;
    }
    for (int k = 0; k < NSM_REGRESSOR_PARAMS; k++) c->theta[k] = 0;
    c->khat = nsm_acc_from_real(NSM_ONE);
    c->nn_abs_f[0] = c->nn_abs_f[1] = 0;
    c->kdsq_abs_f[0] = c->kdsq_abs_f[1] = 0;
    c->ki_fac = c->cfg.ki_early;
}

nsm_real nsm_ctrl_ki_factor(const nsm_ctrl *c) { return c->ki_fac; }

void nsm_ctrl_reset_gravity(nsm_ctrl *c) { c->theta_g[0] = c->theta_g[1] = 0; }

int nsm_ctrl_encoder_is_coarse(const nsm_ctrl_config *cfg)
{
    /* an unknown encoder (0) is taken as coarse: the safe gains until the board is told its cpr */
    return cfg != NULL && cfg->coarse_cpr > 0u && cfg->enc_cpr <= cfg->coarse_cpr;
}

int nsm_ctrl_init(nsm_ctrl *c, const nsm_ctrl_config *cfg)
{
    if (c == NULL || cfg == NULL) return NSM_ERR_ARG;
    if (nsm_ctrl_config_check(cfg) != NSM_OK) return NSM_ERR_CONFIG;
    c->cfg = *cfg;
    if (nsm_ctrl_encoder_is_coarse(cfg)) {
        for (int i = 0; i < 2; i++) c->cfg.alpha[i] = nsm_mul(cfg->alpha[i], cfg->coarse_scale);
        c->cfg.lambda = nsm_mul(cfg->lambda, cfg->coarse_scale);
        if (cfg->coarse_vel_lpf_rad_s > 0 && cfg->drive_vel_bw_rad_s >= cfg->coarse_pll_min_rad_s)
            c->cfg.vel_lpf_rad_s = cfg->coarse_vel_lpf_rad_s;
    }
    c->inv_l_est[0] = nsm_div(NSM_ONE, cfg->geom_est.l1_m);
    c->inv_l_est[1] = nsm_div(NSM_ONE, cfg->geom_est.l2_m);
    c->sd_decay = NSM_ONE;
    c->dt_s = 0;
    c->dt_us = 0;
    for (int i = 0; i < 2; i++) {
        for (int k = 0; k < NSM_ADALINE_INPUTS; k++) {
            nsm_real lim = (k == 3 && cfg->wa_max[i] > 0) ? cfg->wa_max[i] : cfg->w_max;
            c->w_lim[i][k] = nsm_acc_from_real(lim);
        }
    }
    nsm_ctrl_reset(c);
    nsm_ctrl_reset_gravity(c);
    return NSM_OK;
}

/* time constant of the K_i schedule's torque filters, s */
#define KI_SHARE_TAU_S NSM_R(1.0)

void nsm_ctrl_prepare_dt(nsm_ctrl *c, uint32_t dt_us)
{
    /* a 64-bit division and an exponential: not in every tick on a Cortex-M3 */
    c->dt_us = dt_us;
    c->dt_s = nsm_acc_from_us(dt_us);
    c->sd_decay = nsm_exp_neg(nsm_neg(nsm_mul(c->cfg.kappa, nsm_acc_to_real(c->dt_s))));
    nsm_real wdt = nsm_mul(c->cfg.vel_lpf_rad_s, nsm_acc_to_real(c->dt_s)); /* w dt, dimensionless */
    c->lpf_a = nsm_ldexp(wdt, 1);                                           /* 2 w dt */
    c->lpf_b = nsm_mul(c->cfg.vel_lpf_rad_s, wdt);                          /* w^2 dt, 1/s */
    c->share_a = nsm_min(NSM_ONE, nsm_div(nsm_acc_to_real(c->dt_s), KI_SHARE_TAU_S));
    c->ki_step = nsm_div(nsm_mul(nsm_sub(NSM_ONE, c->cfg.ki_early), nsm_acc_to_real(c->dt_s)), c->cfg.ki_ramp_s);
}

static nsm_acc acc_clamp(nsm_acc a, nsm_real lim)
{
    nsm_acc hi = nsm_acc_from_real(lim);
    return a > hi ? hi : (a < -hi ? -hi : a);
}

static void zero_out(nsm_ctrl_out *o)
{
    nsm_vec2 z = {{0, 0}};
    o->tau_Nm = o->x_m = o->dx_m = o->dxd_m_s = o->sx_m_s = o->se_m_s = z;
    o->xr_dot_m_s = o->qr_dot_rad_s = o->sq_rad_s = o->qdd_cont_rad_s2 = o->nn_Nm = z;
    o->flags = 0;
}

/* y = a * x with x in the accumulator format: keeps the resolution of x
 * (Xr_dot) through the inverse Jacobian, whose entries reach 1e2..1e4. */
static void mat_mul_wide(const nsm_mat2 *a, const nsm_wvec2 *x, nsm_vec2 *y)
{
    for (int i = 0; i < 2; i++) {
        y->v[i] = nsm_acc_to_real(nsm_acc_add(nsm_acc_scale(x->v[0], a->m[i][0]), nsm_acc_scale(x->v[1], a->m[i][1])));
    }
}

/* The smooth part of d/dt qr_dot: qdd = Jh^-1 Xdd + d/dt(Jh^-1) Xr_dot. With
 * d/dt(Jh^-1) = -Jh^-1 Jh_dot Jh^-1 and qr_dot = Jh^-1 Xr_dot this is
 * Jh^-1 (Xdd - Jh_dot qr_dot): two matrix-vector products, no matrix chain. */
static void qdd_cont(const nsm_ctrl_config *cfg, const nsm_trig *tr, const nsm_meas *m, const nsm_mat2 *jh_inv,
                     const nsm_vec2 *xdd, const nsm_vec2 *qr_dot, nsm_vec2 *qdd)
{
    nsm_vec2 v;
    nsm_kin_jacobian_dot_mul(&cfg->geom_est, tr, &m->qd_rad_s, qr_dot, &v);
    for (int i = 0; i < 2; i++) v.v[i] = nsm_sub(xdd->v[i], v.v[i]);
    nsm_mat2_mul_vec(jh_inv, &v, qdd);
}

/* Saturate the torque; returns the NSM_CTRL_SAT_* flags. */
static unsigned saturate(const nsm_ctrl_config *cfg, nsm_vec2 *tau)
{
    unsigned f = 0;
    for (int i = 0; i < 2; i++) {
        nsm_real lim = cfg->tau_max_Nm[i];
        if (tau->v[i] > lim || tau->v[i] < nsm_neg(lim)) {
            tau->v[i] = nsm_clamp(tau->v[i], nsm_neg(lim), lim);
            f |= (i == 0) ? NSM_CTRL_SAT_J1 : NSM_CTRL_SAT_J2;
        }
    }
    return f;
}

/* Jacobian-transpose PD: tau = Jh^T F, F = -(Kp dX + Kv dXdot) (a baseline) */
static void jt_pd(const nsm_ctrl_config *cfg, const nsm_trig *tr, nsm_ctrl_out *o)
{
    nsm_mat2 jh;
    nsm_vec2 f;
    nsm_kin_jacobian(&cfg->geom_est, tr, &jh);
    for (int i = 0; i < 2; i++) {
        f.v[i] = nsm_neg(nsm_add(nsm_mul(cfg->kp_jt[i], o->dx_m.v[i]), nsm_mul(cfg->kv_jt[i], o->dxd_m_s.v[i])));
    }
    o->tau_Nm.v[0] = nsm_add(nsm_mul(jh.m[0][0], f.v[0]), nsm_mul(jh.m[1][0], f.v[1]));
    o->tau_Nm.v[1] = nsm_add(nsm_mul(jh.m[0][1], f.v[0]), nsm_mul(jh.m[1][1], f.v[1]));
    o->flags = saturate(cfg, &o->tau_Nm);
}

/* Theorem 1: 2-link regressor Y(q, qd, qr_dot, qr_ddot), 2 x 5, parameters
 * [I1+m1 lc1^2+I2+m2(l1^2+lc2^2), m2 l1 lc2, I2+m2 lc2^2, (m1 lc1+m2 l1) g, m2 lc2 g]. */
static void regressor(const nsm_trig *t, const nsm_meas *m, const nsm_vec2 *v, const nsm_vec2 *a,
                      nsm_real y[2][NSM_REGRESSOR_PARAMS])
{
    nsm_real c2 = nsm_add(nsm_mul(t->c12, t->c1), nsm_mul(t->s12, t->s1)); /* cos(q12 - q1) */
    nsm_real s2 = nsm_sub(nsm_mul(t->s12, t->c1), nsm_mul(t->c12, t->s1)); /* sin(q12 - q1) */
    nsm_real qd1 = m->qd_rad_s.v[0], qd2 = m->qd_rad_s.v[1];
    nsm_real cor1 = nsm_add(nsm_mul(qd2, v->v[0]), nsm_mul(nsm_add(qd1, qd2), v->v[1]));
    y[0][0] = a->v[0];
    y[0][1] = nsm_sub(nsm_mul(c2, nsm_add(nsm_ldexp(a->v[0], 1), a->v[1])), nsm_mul(s2, cor1));
    y[0][2] = a->v[1];
    y[0][3] = t->c1;
    y[0][4] = t->c12;
    y[1][0] = 0;
    y[1][1] = nsm_add(nsm_mul(c2, a->v[0]), nsm_mul(nsm_mul(s2, qd1), v->v[0]));
    y[1][2] = nsm_add(a->v[0], a->v[1]);
    y[1][3] = 0;
    y[1][4] = t->c12;
}

/* What every law of one step shares: the trigonometry of q, the inverse of the estimated Jacobian
 * and alpha Delta X in the accumulator format. */
typedef struct {
    nsm_trig tr;
    nsm_mat2 jh_inv;
    nsm_wvec2 adxw; /* alpha Delta X, m/s */
} step_ctx;

/* Cartesian state from the nominal kinematics: X = f(q), Xdot = J(q) qdot, Delta X, Delta Xdot, S_x. */
static void cartesian_state(const nsm_ctrl_config *cfg, const nsm_meas *m, const nsm_traj_sample *r, step_ctx *s,
                            nsm_ctrl_out *o)
{
    nsm_mat2 j;
    nsm_vec2 xd;
    nsm_wvec2 xw, dxw; /* X, Delta X in the accumulator format */
    nsm_kin_trig(&m->q_rad, &s->tr);
    nsm_kin_fk(&cfg->geom_nominal, &s->tr, &xw);
    nsm_kin_jacobian(&cfg->geom_nominal, &s->tr, &j);
    nsm_mat2_mul_vec(&j, &m->qd_rad_s, &xd);
    for (int i = 0; i < 2; i++) {
        dxw.v[i] = nsm_acc_sub(xw.v[i], r->x_m.v[i]);
        s->adxw.v[i] = nsm_acc_scale(dxw.v[i], cfg->alpha[i]);
        o->x_m.v[i] = nsm_acc_to_real(xw.v[i]);
        o->dx_m.v[i] = nsm_acc_to_real(dxw.v[i]);
        o->dxd_m_s.v[i] = nsm_sub(xd.v[i], r->xd_m_s.v[i]);
        o->sx_m_s.v[i] = nsm_add(o->dxd_m_s.v[i], nsm_acc_to_real(s->adxw.v[i]));
    }
}

/* Theorem 1 reference (PD, ADAPTIVE): Xr1_dot = Xd_dot - alpha dX (eq. 10), its derivative xr_ddot,
 * qr_dot = Jh^-1 Xr1_dot and S_q = qdot - qr_dot. */
static void joint_reference_t1(const nsm_ctrl_config *cfg, const nsm_meas *m, const nsm_traj_sample *r,
                               const step_ctx *s, nsm_ctrl_out *o, nsm_vec2 *xr_ddot)
{
    nsm_wvec2 xrw; /* Xr1_dot in the accumulator format */
    for (int i = 0; i < 2; i++) {
        xrw.v[i] = nsm_acc_sub(nsm_acc_from_real(r->xd_m_s.v[i]), s->adxw.v[i]);
        o->xr_dot_m_s.v[i] = nsm_acc_to_real(xrw.v[i]);
        xr_ddot->v[i] = nsm_sub(r->xdd_m_s2.v[i], nsm_mul(cfg->alpha[i], o->dxd_m_s.v[i]));
    }
    mat_mul_wide(&s->jh_inv, &xrw, &o->qr_dot_rad_s);
    for (int i = 0; i < 2; i++) o->sq_rad_s.v[i] = nsm_sub(m->qd_rad_s.v[i], o->qr_dot_rad_s.v[i]);
}

/* NSM_LAW_PD: tau = -K_d S_q (Theorem 1 without the model term). */
static void law_pd(nsm_ctrl *c, const nsm_meas *m, const nsm_traj_sample *r, const step_ctx *s, nsm_ctrl_out *o)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_vec2 xr_ddot;
    joint_reference_t1(cfg, m, r, s, o, &xr_ddot);
    for (int i = 0; i < 2; i++) o->tau_Nm.v[i] = nsm_neg(nsm_mul(cfg->kd[i], o->sq_rad_s.v[i]));
    o->flags = saturate(cfg, &o->tau_Nm);
}

/* NSM_LAW_ADAPTIVE (Theorem 1): tau = Y theta - K_d S_q, theta' = -Gamma Y^T S_q unless saturated. */
static void law_adaptive(nsm_ctrl *c, const nsm_meas *m, const nsm_traj_sample *r, const step_ctx *s,
                         nsm_ctrl_out *o)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_vec2 xr_ddot;
    nsm_real y[2][NSM_REGRESSOR_PARAMS];
    joint_reference_t1(cfg, m, r, s, o, &xr_ddot);
    qdd_cont(cfg, &s->tr, m, &s->jh_inv, &xr_ddot, &o->qr_dot_rad_s, &o->qdd_cont_rad_s2);
    regressor(&s->tr, m, &o->qr_dot_rad_s, &o->qdd_cont_rad_s2, y);
    for (int i = 0; i < 2; i++) {
        nsm_real sum = 0;
        for (int k = 0; k < NSM_REGRESSOR_PARAMS; k++) sum = nsm_mac(y[i][k], nsm_acc_to_real(c->theta[k]), sum);
        o->nn_Nm.v[i] = sum;
        o->tau_Nm.v[i] = nsm_sub(sum, nsm_mul(cfg->kd[i], o->sq_rad_s.v[i]));
    }
    o->flags = saturate(cfg, &o->tau_Nm);
    if ((o->flags & (NSM_CTRL_SAT_J1 | NSM_CTRL_SAT_J2)) != 0u) return;
    for (int k = 0; k < NSM_REGRESSOR_PARAMS; k++) {
        nsm_real g = nsm_add(nsm_mul(y[0][k], o->sq_rad_s.v[0]), nsm_mul(y[1][k], o->sq_rad_s.v[1]));
        nsm_acc inc = nsm_acc_mul(nsm_neg(nsm_mul(cfg->gamma_theta, g)), c->dt_s);
        c->theta[k] = acc_clamp(nsm_acc_add(c->theta[k], inc), cfg->theta_max);
    }
}

/* S_d = S_x(t0) exp(-kappa (t - t0)), S_x(t0) from the first sample: S_e(t0) = 0 */
static void nsmc_sd(nsm_ctrl *c, const nsm_ctrl_out *o)
{
    if (!c->started) {
        for (int i = 0; i < 2; i++) c->sd[i] = nsm_acc_from_real(o->sx_m_s.v[i]);
        c->started = 1;
    } else {
        for (int i = 0; i < 2; i++) c->sd[i] = nsm_acc_scale(c->sd[i], c->sd_decay);
    }
}

/* Theorem 2 reference: S_e, th = tanh(lambda S_e), Xr_dot (eq. 12) and its smooth derivative xdd_cont. */
static void nsmc_reference(const nsm_ctrl *c, const nsm_traj_sample *r, const step_ctx *s, nsm_ctrl_out *o,
                           nsm_wvec2 *xrw, nsm_vec2 *th, nsm_vec2 *xdd_cont)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    for (int i = 0; i < 2; i++) {
        /* K_i sigma's derivative: K_i times sigma's rate (the schedule's factor on the rate) */
        nsm_real ki_rate = c->ki_fac < NSM_ONE ? nsm_mul(cfg->ki[i], c->ki_fac) : cfg->ki[i];
        nsm_real sd = nsm_acc_to_real(c->sd[i]);
        o->se_m_s.v[i] = nsm_sub(o->sx_m_s.v[i], sd);
        th->v[i] = nsm_tanh(nsm_mul(cfg->lambda, o->se_m_s.v[i]));
        /* eq. 12: Xr_dot = Xd_dot - alpha dX + S_d - K_i sigma */
        nsm_acc ki_sigma = nsm_acc_scale(c->sigma[i], cfg->ki[i]);
        xrw->v[i] =
            nsm_acc_sub(nsm_acc_add(nsm_acc_sub(nsm_acc_from_real(r->xd_m_s.v[i]), s->adxw.v[i]), c->sd[i]), ki_sigma);
        o->xr_dot_m_s.v[i] = nsm_acc_to_real(xrw->v[i]);
        /* smooth part of d/dt Xr_dot: Xdd_d - alpha dXd - kappa S_d - K_i tanh(lambda S_e) */
        xdd_cont->v[i] = nsm_sub(nsm_sub(nsm_sub(r->xdd_m_s2.v[i], nsm_mul(cfg->alpha[i], o->dxd_m_s.v[i])),
                                         nsm_mul(cfg->kappa, sd)),
                                 nsm_mul(ki_rate, th->v[i]));
    }
}

/* 1 if dt is below a second (every control tick): then every integrator increment rate * dt (nsm_acc_mul) is below
 * 2^47 in magnitude in the fixed build, as is every integrator state clamped to an nsm_real limit (the weights,
 * sigma): their sum cannot saturate (acc_add_small). */
static int dt_below_1s(const nsm_ctrl *c)
{
#if defined(NSM_FIXED) && NSM_FIXED
    return (uint64_t)c->dt_s < (UINT64_C(1) << 32);
#else
    (void)c;
    return 1; /* float: nsm_acc_add is a + b */
#endif
}

/* a + b for |a|, |b| < 2^48: nsm_acc_add's result without its saturation checks (the sum cannot saturate) */
static nsm_acc acc_add_small(nsm_acc a, nsm_acc b)
{
#if defined(NSM_FIXED) && NSM_FIXED
    return (nsm_acc)((uint64_t)a + (uint64_t)b); /* |a + b| < 2^49: the modulo conversion is exact */
#else
    return a + b;
#endif
}

/* sum of x_k^2 in the accumulator format, saturating: the chain of nsm_acc_add of nsm_mul_wide, bit for bit. Fixed:
 * one unsigned 64-bit sum (four squares below 2^62 cannot wrap), saturated once (the chain of nonnegative terms
 * saturates once and stays at NSM_ACC_MAX). */
static nsm_acc sum_sq(const nsm_real x[NSM_ADALINE_INPUTS])
{
#if defined(NSM_FIXED) && NSM_FIXED
    uint64_t s = 0u;
    for (int k = 0; k < NSM_ADALINE_INPUTS; k++) {
        uint32_t m = x[k] < 0 ? 0u - (uint32_t)x[k] : (uint32_t)x[k];
        s += (uint64_t)m * m;
    }
    return s > (uint64_t)NSM_ACC_MAX ? NSM_ACC_MAX : (nsm_acc)s;
#else
    nsm_acc n2 = 0;
    for (int k = 0; k < NSM_ADALINE_INPUTS; k++) n2 = nsm_acc_add(n2, nsm_mul_wide(x[k], x[k]));
    return n2;
#endif
}

/* eq. 26 for joint i: W' = -Gamma X S_q, projected onto |w| <= w_max; optionally normalised by
 * 1 + mu |x|^2 (alpha-LMS), which bounds the loop gain of the learning whatever the size of the inputs */
static void nsmc_learn(nsm_ctrl *c, unsigned i, const nsm_real x[NSM_ADALINE_INPUTS], nsm_real sq_rad_s)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_real g = nsm_neg(nsm_mul(cfg->gamma, sq_rad_s));
    int short_dt = dt_below_1s(c);
    if (cfg->gamma_norm > 0) {
        nsm_real den = nsm_add(NSM_ONE, nsm_acc_to_real(nsm_acc_scale(sum_sq(x), cfg->gamma_norm)));
        g = nsm_div(g, den);
    }
    for (int k = 0; k < NSM_ADALINE_INPUTS; k++) {
        nsm_acc inc = nsm_acc_mul(nsm_mul(g, x[k]), c->dt_s);
        nsm_acc w = short_dt ? acc_add_small(c->w[i][k], inc) : nsm_acc_add(c->w[i][k], inc), hi = c->w_lim[i][k];
        c->w[i][k] = w > hi ? hi : (w < -hi ? -hi : w);
    }
}

/* The gravity estimate (docs/design.md, "The gravity estimate"): the torque of gravity on a 2-link arm is
 * exactly Y_g theta_g with Y_g = [[c1, c12], [0, c12]] and theta_g = (g1, g2) = ((m1 lc1 + m2 l1) g, m2 lc2 g);
 * theta_g' = -gamma_g Y_g^T S_q (the passivity-based adaptive law of the regressor), projected onto
 * |theta_g,j| <= g_max_j. In a horizontal plane theta_g stays near 0. */
static void gravity_learn(nsm_ctrl *c, const nsm_trig *tr, const nsm_vec2 *sq_rad_s, nsm_real rate)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_real y1 = nsm_mul(tr->c1, sq_rad_s->v[0]);
    nsm_real y2 = nsm_mul(tr->c12, nsm_add(sq_rad_s->v[0], sq_rad_s->v[1]));
    nsm_real g = nsm_neg(rate);
    c->theta_g[0] = acc_clamp(nsm_acc_add(c->theta_g[0], nsm_acc_mul(nsm_mul(g, y1), c->dt_s)), cfg->g_max_Nm[0]);
    c->theta_g[1] = acc_clamp(nsm_acc_add(c->theta_g[1], nsm_acc_mul(nsm_mul(g, y2), c->dt_s)), cfg->g_max_Nm[1]);
}

/* tau_g = Y_g theta_g (zero while theta_g is: the paper's law is unchanged) */
static void gravity_torque(const nsm_ctrl *c, const nsm_trig *tr, nsm_vec2 *tg)
{
    nsm_real g2 = nsm_mul(tr->c12, nsm_acc_to_real(c->theta_g[1]));
    tg->v[0] = nsm_mac(tr->c1, nsm_acc_to_real(c->theta_g[0]), g2);
    tg->v[1] = g2;
}

int nsm_ctrl_settle_step(nsm_ctrl *c, const nsm_meas *m, const nsm_wvec2 *q0_rad, uint32_t dt_us, nsm_ctrl_out *o)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_trig tr, tr0;
    nsm_vec2 tg, sig;
    nsm_wvec2 xw, x0w;
    if (dt_us != c->dt_us) nsm_ctrl_prepare_dt(c, dt_us);
    zero_out(o);
    nsm_kin_trig(&m->q_rad, &tr);
    nsm_kin_trig(q0_rad, &tr0);
    nsm_kin_fk(&cfg->geom_nominal, &tr, &xw);
    nsm_kin_fk(&cfg->geom_nominal, &tr0, &x0w);
    gravity_torque(c, &tr, &tg);
    for (int i = 0; i < 2; i++) {
        nsm_real e = nsm_acc_to_real(nsm_acc_sub(m->q_rad.v[i], q0_rad->v[i]));
        sig.v[i] = nsm_mac(cfg->settle_lambda, e, m->qd_rad_s.v[i]);
        o->sq_rad_s.v[i] = sig.v[i];
        o->nn_Nm.v[i] = tg.v[i];
        o->x_m.v[i] = nsm_acc_to_real(xw.v[i]);
        o->dx_m.v[i] = nsm_acc_to_real(nsm_acc_sub(xw.v[i], x0w.v[i]));
        o->tau_Nm.v[i] = nsm_sub(nsm_sub(tg.v[i], nsm_mul(cfg->settle_kp[i], e)),
                                 nsm_mul(cfg->settle_kv[i], m->qd_rad_s.v[i]));
    }
    o->flags = saturate(cfg, &o->tau_Nm);
    gravity_learn(c, &tr, &sig, cfg->settle_rate);
    return NSM_OK;
}

int nsm_ctrl_joint_step(nsm_ctrl *c, const nsm_meas *m, const nsm_traj_sample *qr, uint32_t dt_us, nsm_ctrl_out *o)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_trig tr, trr;
    nsm_vec2 tg;
    nsm_wvec2 xw, xrw;
    if (dt_us != c->dt_us) nsm_ctrl_prepare_dt(c, dt_us);
    zero_out(o);
    nsm_kin_trig(&m->q_rad, &tr);
    nsm_kin_trig(&qr->x_m, &trr);
    nsm_kin_fk(&cfg->geom_nominal, &tr, &xw);
    nsm_kin_fk(&cfg->geom_nominal, &trr, &xrw);
    gravity_torque(c, &tr, &tg);
    for (int i = 0; i < 2; i++) {
        nsm_real e = nsm_acc_to_real(nsm_acc_sub(m->q_rad.v[i], qr->x_m.v[i]));
        nsm_real ed = nsm_sub(m->qd_rad_s.v[i], qr->xd_m_s.v[i]);
        o->qr_dot_rad_s.v[i] = qr->xd_m_s.v[i];
        o->sq_rad_s.v[i] = ed;
        o->nn_Nm.v[i] = tg.v[i];
        o->x_m.v[i] = nsm_acc_to_real(xw.v[i]);
        o->dx_m.v[i] = nsm_acc_to_real(nsm_acc_sub(xw.v[i], xrw.v[i]));
        o->tau_Nm.v[i] = nsm_sub(nsm_sub(tg.v[i], nsm_mul(cfg->settle_kp[i], e)), nsm_mul(cfg->settle_kv[i], ed));
    }
    o->flags = saturate(cfg, &o->tau_Nm);
    return NSM_OK;
}

/* The online Jacobian-scale estimate (docs/design.md, "The envelope preset"): with Jh^-1 used as
 * k^ Jh^-1 the sliding integral settles at K_i sigma = (1 - k / k^) Xd_dot, so the projection of
 * K_i sigma on Xd_dot tells the sign and size of k^'s error: k^' = -rate k^ (K_i sigma . Xd_dot) /
 * (|Xd_dot|^2 + eps). Runs only while no torque saturates (with sigma). */
#define KHAT_EPS_M2_S2 NSM_R(1e-3)
static void nsmc_khat(nsm_ctrl *c, const nsm_traj_sample *r)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_real num = 0, den = KHAT_EPS_M2_S2, kh = nsm_acc_to_real(c->khat);
    nsm_acc hi = nsm_acc_from_real(cfg->khat_max), lo = nsm_acc_from_real(cfg->khat_min);
    for (int i = 0; i < 2; i++) {
        nsm_real kis = nsm_acc_to_real(nsm_acc_scale(c->sigma[i], cfg->ki[i]));
        num = nsm_mac(kis, r->xd_m_s.v[i], num);
        den = nsm_mac(r->xd_m_s.v[i], r->xd_m_s.v[i], den);
    }
    c->khat = nsm_acc_sub(c->khat, nsm_acc_mul(nsm_mul(nsm_mul(cfg->khat_rate, kh), nsm_div(num, den)), c->dt_s));
    c->khat = c->khat > hi ? hi : (c->khat < lo ? lo : c->khat);
}

/* The early-learning schedule of K_i (docs/design.md, "The early-learning margin"): the share of the torque the
 * ADALINE carries, |nn| / (|nn| + |K_d S_q|) low-passed, is about the fraction of the inverse dynamics learned so
 * far (the damping term carries the rest). Once both joints' shares reach ki_share the factor on sigma's rate ramps
 * from ki_early to 1 (ki_step per step) and never falls (a hold at rest, where both torques are small, does not
 * undo it). The share is compared without a division: nn >= share (nn + |K_d S_q| + eps). */
#define KI_SHARE_EPS_NM NSM_R(0.01)
static void nsmc_ki_schedule(nsm_ctrl *c, const nsm_ctrl_out *o)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    int learned = 1;
    if (c->ki_fac >= NSM_ONE) return;
    for (int i = 0; i < 2; i++) {
        nsm_real kdsq = nsm_abs(nsm_mul(cfg->kd[i], o->sq_rad_s.v[i]));
        c->nn_abs_f[i] = nsm_add(c->nn_abs_f[i], nsm_mul(c->share_a, nsm_sub(nsm_abs(o->nn_Nm.v[i]), c->nn_abs_f[i])));
        c->kdsq_abs_f[i] = nsm_add(c->kdsq_abs_f[i], nsm_mul(c->share_a, nsm_sub(kdsq, c->kdsq_abs_f[i])));
        nsm_real total = nsm_add(nsm_add(c->nn_abs_f[i], c->kdsq_abs_f[i]), KI_SHARE_EPS_NM);
        if (c->nn_abs_f[i] < nsm_mul(cfg->ki_share, total)) learned = 0;
    }
    if (learned || c->ki_fac > cfg->ki_early) c->ki_fac = nsm_min(NSM_ONE, nsm_add(c->ki_fac, c->ki_step));
}

/* NSM_LAW_NSMC (Theorem 2): eqs. 12-26. */
static void law_nsmc(nsm_ctrl *c, const nsm_meas *m, const nsm_traj_sample *r, const step_ctx *s, nsm_ctrl_out *o)
{
    const nsm_ctrl_config *cfg = &c->cfg;
    nsm_wvec2 xrw; /* Xr_dot in the accumulator format */
    nsm_vec2 th, xdd_cont;
    nsm_real x[2][NSM_ADALINE_INPUTS];
    nsmc_sd(c, o);
    nsmc_reference(c, r, s, o, &xrw, &th, &xdd_cont);
    /* eqs. 18-19: qr_dot = Jh^-1 Xr_dot, S_q = qdot - qr_dot */
    mat_mul_wide(&s->jh_inv, &xrw, &o->qr_dot_rad_s);
    /* eqs. 14-15, 20 */
    qdd_cont(cfg, &s->tr, m, &s->jh_inv, &xdd_cont, &o->qr_dot_rad_s, &o->qdd_cont_rad_s2);
    nsm_vec2 tg = {{0, 0}};
    if (cfg->gamma_g > 0 || cfg->settle_s > 0) gravity_torque(c, &s->tr, &tg);
    for (int i = 0; i < 2; i++) {
        o->sq_rad_s.v[i] = nsm_sub(m->qd_rad_s.v[i], o->qr_dot_rad_s.v[i]);
        /* eq. 23: ADALINE inputs of joint i (the first one optionally the gravity torque's shape) */
        x[i][0] = cfg->adaline_x0 == 1 ? (i == 0 ? s->tr.c1 : s->tr.c12) : nsm_acc_to_real(m->q_rad.v[i]);
        x[i][1] = m->qd_rad_s.v[i];
        x[i][2] = o->qr_dot_rad_s.v[i];
        x[i][3] = o->qdd_cont_rad_s2.v[i];
        nsm_real y = 0;
        for (int k = 0; k < NSM_ADALINE_INPUTS; k++) y = nsm_mac(x[i][k], nsm_acc_to_real(c->w[i][k]), y);
        if (cfg->gamma_g > 0 || cfg->settle_s > 0) y = nsm_add(y, tg.v[i]);
        o->nn_Nm.v[i] = y;
        /* eq. 25: tau = -K_d S_q + X^T W (+ Y_g theta_g) */
        o->tau_Nm.v[i] = nsm_sub(y, nsm_mul(cfg->kd[i], o->sq_rad_s.v[i]));
    }
    o->flags = saturate(cfg, &o->tau_Nm);
    nsmc_ki_schedule(c, o);
    /* Integrators. While a torque saturates, learning and sigma are frozen
     * (conditional integration): a long saturation cannot wind them up. With learn_in_sat the
     * weights (bounded by their projection) keep learning and only sigma and k^ freeze: a loop
     * that starts saturated with W = 0 is unstable, and frozen weights would keep it there. */
    if ((o->flags & (NSM_CTRL_SAT_J1 | NSM_CTRL_SAT_J2)) != 0u) {
        if (cfg->learn_in_sat) {
            for (int i = 0; i < 2; i++) nsmc_learn(c, (unsigned)i, x[i], o->sq_rad_s.v[i]);
            if (cfg->gamma_g > 0) gravity_learn(c, &s->tr, &o->sq_rad_s, cfg->gamma_g);
        }
        return;
    }
    if (cfg->gamma_g > 0) gravity_learn(c, &s->tr, &o->sq_rad_s, cfg->gamma_g);
    for (int i = 0; i < 2; i++) {
        nsmc_learn(c, (unsigned)i, x[i], o->sq_rad_s.v[i]);
        /* eq. 12: sigma' = sgn(S_e) (or its smooth version) */
        nsm_real rate = cfg->sigma_smooth ? th.v[i] : nsm_sgn(o->se_m_s.v[i]);
        if (c->ki_fac < NSM_ONE) rate = nsm_mul(rate, c->ki_fac);
        nsm_acc inc = nsm_acc_mul(rate, c->dt_s);
        c->sigma[i] = acc_clamp(dt_below_1s(c) ? acc_add_small(c->sigma[i], inc) : nsm_acc_add(c->sigma[i], inc),
                                cfg->sigma_max_s);
    }
    if (cfg->khat_rate > 0) nsmc_khat(c, r);
}

/* The velocity filter (vel_lpf_rad_s = w): a critically damped second-order tracking filter, type 2 like the
 * drive's PLL, so it follows a constant acceleration without lag (a first-order low-pass lags a moving arm by
 * qdd / w): predict qd_p = qd_f + a_f dt, e = qd - qd_p, qd_f = qd_p + 2 w dt e, a_f += w^2 dt e. Above w it
 * rolls off as 2 w / s. Started on the first sample after a restart (docs/design.md, "Encoder resolution and
 * the velocity estimate"). */
static const nsm_meas *filter_velocity(nsm_ctrl *c, const nsm_meas *m, nsm_meas *mf)
{
    if (c->cfg.vel_lpf_rad_s <= 0) return m;
    *mf = *m;
    for (int i = 0; i < 2; i++) {
        if (c->qd_f_valid) {
            nsm_real pred = nsm_add(c->qd_f[i], nsm_acc_to_real(nsm_acc_mul(c->qdd_f[i], c->dt_s)));
            nsm_real e = nsm_sub(m->qd_rad_s.v[i], pred);
            c->qd_f[i] = nsm_mac(c->lpf_a, e, pred);
            c->qdd_f[i] = nsm_mac(c->lpf_b, e, c->qdd_f[i]);
        } else {
            c->qd_f[i] = m->qd_rad_s.v[i];
            c->qdd_f[i] = 0;
        }
        mf->qd_rad_s.v[i] = c->qd_f[i];
    }
    c->qd_f_valid = 1;
    return mf;
}

int nsm_ctrl_step(nsm_ctrl *c, const nsm_meas *m_in, const nsm_traj_sample *r, uint32_t dt_us, nsm_ctrl_out *o)
{
    step_ctx s;
    nsm_meas mf;
    if (dt_us != c->dt_us) nsm_ctrl_prepare_dt(c, dt_us);
    const nsm_meas *m = filter_velocity(c, m_in, &mf);
    zero_out(o);
    cartesian_state(&c->cfg, m, r, &s, o);
    /* The inverse of the estimated Jacobian (eq. 18), with the singularity guard */
    if (nsm_kin_jacobian_inv(c->inv_l_est, &s.tr, c->cfg.sin_q2_min, &s.jh_inv) != NSM_OK) {
        o->flags = NSM_CTRL_SINGULAR;
        return NSM_ERR_SINGULAR;
    }
    if (c->cfg.law == NSM_LAW_NSMC && c->cfg.khat_rate > 0) {
        nsm_real kh = nsm_acc_to_real(c->khat);
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 2; j++) s.jh_inv.m[i][j] = nsm_mul(s.jh_inv.m[i][j], kh);
    }
    switch (c->cfg.law) {
    case NSM_LAW_JT_PD: jt_pd(&c->cfg, &s.tr, o); break;
    case NSM_LAW_PD: law_pd(c, m, r, &s, o); break;
    case NSM_LAW_ADAPTIVE: law_adaptive(c, m, r, &s, o); break;
    case NSM_LAW_NSMC:
    default: law_nsmc(c, m, r, &s, o); break;
    }
    return NSM_OK;
}
