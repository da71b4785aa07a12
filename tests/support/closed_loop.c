/* Closed-loop experiment runner for tests and tuning (see closed_loop.h). */
#include "closed_loop.h"
#include "nsm_err.h"
#include "ref_ctrl.h"
#include "test_util.h"

#include <math.h>
#include <string.h>

void cl_default(cl_scenario *s, nsm_preset preset)
{
    nsm_ctrl_preset(preset, &s->cfg);
    arm_model_table1(&s->arm);
    s->offset_m[0] = 0.05;
    s->offset_m[1] = 0.0;
    s->duration_s = 5.0;
    s->metric_from_s = 1.0;
    s->cpr = 0;
    s->pll_bw_rad_s = 0.0;
    s->delay_ticks = 0;
    s->use_reference = 0;
}

void cl_set_realistic(cl_scenario *s)
{
    s->cpr = 65536ul;
    s->pll_bw_rad_s = 1000.0;
    s->delay_ticks = 1;
}

/* The drive's velocity estimate: an ODrive-style PLL at 8 kHz on the encoder
 * counts (floor phase detector), fed with the angle interpolated over the ms. */
typedef struct {
    double pos, vel; /* counts, counts/s */
    double kp, ki;
    int locked;
} pll_state;

static void pll_update(pll_state *p, double c0, double c1)
{
    const int n = 8;
    const double dt = 1e-3 / n;
    if (!p->locked) {
        p->pos = floor(c1);
        p->vel = 0;
        p->locked = 1;
        return;
    }
    for (int i = 1; i <= n; i++) {
        p->pos += dt * p->vel;
        double delta = floor(c0 + (c1 - c0) * i / n) - floor(p->pos);
        p->pos += p->kp * dt * delta;
        p->vel += p->ki * dt * delta;
    }
}

void cl_set_uncertainty(cl_scenario *s, double k)
{
    s->cfg.geom_est.l1_m = tu_r(k * 0.5);
    s->cfg.geom_est.l2_m = tu_r(k * 0.35);
}

static double quantise(double q_rad, unsigned long cpr)
{
    if (cpr == 0) return q_rad;
    double step = 2.0 * 3.14159265358979323846 / (double)cpr;
    return floor(q_rad / step + 0.5) * step;
}

ref_cfg cl_ref_cfg(const nsm_ctrl_config *cfg)
{
    ref_cfg rc;
    memset(&rc, 0, sizeof rc);
    for (int i = 0; i < 2; i++) {
        rc.kd[i] = tu_d(cfg->kd[i]);
        rc.alpha[i] = tu_d(cfg->alpha[i]);
        rc.ki[i] = tu_d(cfg->ki[i]);
        rc.tau_max[i] = tu_d(cfg->tau_max_Nm[i]);
    }
    rc.kappa = tu_d(cfg->kappa);
    rc.gamma = tu_d(cfg->gamma);
    rc.gamma_norm = tu_d(cfg->gamma_norm);
    rc.lambda = tu_d(cfg->lambda);
    rc.sigma_smooth = cfg->sigma_smooth;
    rc.l1 = tu_d(cfg->geom_nominal.l1_m);
    rc.l2 = tu_d(cfg->geom_nominal.l2_m);
    rc.l1h = tu_d(cfg->geom_est.l1_m);
    rc.l2h = tu_d(cfg->geom_est.l2_m);
    return rc;
}

int cl_run(const cl_scenario *s, cl_result *r)
{
    static nsm_ctrl c; /* static: keeps the test's stack small; not re-entrant */
    nsm_traj circle;
    nsm_traj_paper_circle(&circle);
    nsm_ctrl_config cc = s->cfg;
    /* the board is told its encoder (enc_cpr 0 = unknown gets the coarse gains): the model's, or the ideal one */
    if (cc.enc_cpr == 0u) cc.enc_cpr = s->cpr > 0 ? (uint32_t)s->cpr : 0x7FFFFFFFu;
    if (nsm_ctrl_init(&c, &cc) != NSM_OK) return -1;
    ref_cfg rc = cl_ref_cfg(&s->cfg);
    ref_state rs = {0};

    nsm_traj_sample ref;
    nsm_traj_eval(&circle, 0, &ref);
    double x0[2] = {nsm_acc_to_double(ref.x_m.v[0]) + s->offset_m[0], nsm_acc_to_double(ref.x_m.v[1]) + s->offset_m[1]};
    arm_state st = {{0, 0}, {0, 0}};
    if (!arm_model_ik(&s->arm, x0, st.q)) return -1;

    long n = (long)(s->duration_s * 1000.0 + 0.5);
    long n_from = (long)(s->metric_from_s * 1000.0 + 0.5);
    double se_all = 0, se_after = 0, max_after = 0, prev_tau[2] = {0, 0};
    double q_prev[2] = {quantise(st.q[0], s->cpr), quantise(st.q[1], s->cpr)};
    double q_true_prev[2] = {st.q[0], st.q[1]};
    double tau_delayed[2] = {0, 0};
    pll_state pll[2];
    memset(pll, 0, sizeof pll);
    for (int i = 0; i < 2; i++) {
        pll[i].kp = 2.0 * s->pll_bw_rad_s;
        pll[i].ki = 0.25 * pll[i].kp * pll[i].kp;
    }
    const double two_pi = 2.0 * 3.14159265358979323846;
    *r = (cl_result){0};
    for (long k = 0; k < n; k++) {
        uint64_t t_us = (uint64_t)k * 1000u;
        nsm_traj_eval(&circle, t_us, &ref);
        /* tracking error of the true arm against the desired path */
        double x[2];
        arm_model_fk(&s->arm, st.q, x);
        double ex = x[0] - nsm_acc_to_double(ref.x_m.v[0]), ey = x[1] - nsm_acc_to_double(ref.x_m.v[1]);
        double e2 = ex * ex + ey * ey;
        se_all += e2;
        if (k >= n_from) {
            se_after += e2;
            if (sqrt(e2) > max_after) max_after = sqrt(e2);
        }
        /* measurement: ideal, or quantised angle with a backward-difference velocity */
        nsm_meas m;
        for (int i = 0; i < 2; i++) {
            double qm = quantise(st.q[i], s->cpr);
            double qdm = s->cpr ? (qm - q_prev[i]) / 1e-3 : st.qd[i];
            if (s->pll_bw_rad_s > 0 && s->cpr) {
                double cpt = (double)s->cpr / two_pi; /* counts per rad */
                pll_update(&pll[i], q_true_prev[i] * cpt, st.q[i] * cpt);
                qm = pll[i].pos / cpt;
                qdm = pll[i].vel / cpt;
            }
            q_prev[i] = qm;
            q_true_prev[i] = st.q[i];
            m.q_rad.v[i] = nsm_acc_from_double(qm);
            m.qd_rad_s.v[i] = tu_r(qdm);
        }
        double tau[2];
        if (s->use_reference) {
            double q[2] = {nsm_acc_to_double(m.q_rad.v[0]), nsm_acc_to_double(m.q_rad.v[1])};
            double qd[2] = {tu_d(m.qd_rad_s.v[0]), tu_d(m.qd_rad_s.v[1])};
            double xdes[2] = {nsm_acc_to_double(ref.x_m.v[0]), nsm_acc_to_double(ref.x_m.v[1])};
            double vdes[2] = {tu_d(ref.xd_m_s.v[0]), tu_d(ref.xd_m_s.v[1])};
            double ades[2] = {tu_d(ref.xdd_m_s2.v[0]), tu_d(ref.xdd_m_s2.v[1])};
            ref_out ro;
            ref_ctrl_step(&rc, &rs, q, qd, xdes, vdes, ades, 1e-3, &ro);
            if (ro.saturated) r->saturated_steps++;
            tau[0] = ro.tau[0];
            tau[1] = ro.tau[1];
        } else {
            nsm_ctrl_out out;
            if (nsm_ctrl_step(&c, &m, &ref, 1000u, &out) != NSM_OK) r->ctrl_errors++;
            if (out.flags & (NSM_CTRL_SAT_J1 | NSM_CTRL_SAT_J2)) r->saturated_steps++;
            tau[0] = tu_d(out.tau_Nm.v[0]);
            tau[1] = tu_d(out.tau_Nm.v[1]);
        }
        for (int i = 0; i < 2; i++) {
            if (k > 0 && k >= n_from) r->tv_Nm_s[i] += fabs(tau[i] - prev_tau[i]);
            prev_tau[i] = tau[i];
            if (fabs(tau[i]) > r->peak_tau_Nm[i]) r->peak_tau_Nm[i] = fabs(tau[i]);
        }
        if (s->delay_ticks > 0) {
            double now[2] = {tau[0], tau[1]};
            tau[0] = tau_delayed[0];
            tau[1] = tau_delayed[1];
            tau_delayed[0] = now[0];
            tau_delayed[1] = now[1];
        }
        arm_model_step(&s->arm, &st, tau, 1e-3, 4);
    }
    r->rms_all_m = sqrt(se_all / (double)n);
    r->rms_after_m = n > n_from ? sqrt(se_after / (double)(n - n_from)) : 0.0;
    r->max_after_m = max_after;
    for (int i = 0; i < 2; i++) r->tv_Nm_s[i] /= (s->duration_s - s->metric_from_s);
    return 0;
}
