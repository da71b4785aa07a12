/* Loop-health monitor of the tracking phase (see nsm_loopmon.h). */
#include "nsm_loopmon.h"

#define LOOPMON_PI 3.14159265f
/* a torque within 2 % of its limit counts as saturated (the controller clamps at the limit) */
#define LOOPMON_SAT_FRAC 0.98f

int nsm_loopmon_config_ok(const nsm_loopmon_config *c)
{
    return c->tau_s > 0 && c->osc_hp_hz > 0 && c->sat_duty_max >= 0 && c->sat_duty_max <= NSM_ONE &&
           c->osc_max_frac >= 0 && c->div_ratio >= 0 && c->div_floor_m >= 0;
}

void nsm_loopmon_init(nsm_loopmon *m, const nsm_loopmon_config *c, nsm_real dt_s, const nsm_real tau_max_Nm[2])
{
    nsm_real rc = nsm_div(NSM_ONE, nsm_mul(NSM_R(2.0f * LOOPMON_PI), c->osc_hp_hz));
    nsm_real dt2 = nsm_ldexp(dt_s, 1); /* each filter runs every other tick (update_filters) */
    m->a = nsm_min(NSM_ONE, nsm_div(dt2, c->tau_s));
    m->hp_c = nsm_div(rc, nsm_add(rc, dt2));
    for (unsigned j = 0; j < 2u; j++) {
        nsm_real lim = nsm_mul(c->osc_max_frac, tau_max_Nm[j]);
        m->osc_ms_max[j] = nsm_mul(lim, lim);
        m->sat_Nm[j] = nsm_mul(NSM_R(LOOPMON_SAT_FRAC), tau_max_Nm[j]);
    }
    {
        nsm_real floor_mm = nsm_mul(c->div_floor_m, NSM_R(1000.0f));
        m->floor_ms = nsm_mul(floor_mm, floor_mm);
    }
    m->ratio2 = nsm_mul(c->div_ratio, c->div_ratio);
    nsm_loopmon_restart(m);
}

void nsm_loopmon_restart(nsm_loopmon *m)
{
    m->duty = 0;
    m->err_ms = 0;
    m->err_min_ms = NSM_REAL_MAX;
    m->ticks = 0u;
    for (unsigned j = 0; j < 2u; j++) {
        m->hp[j] = 0;
        m->tau_prev[j] = 0;
        m->ms[j] = 0;
    }
}

/* y += a (x - y) */
static nsm_real lowpass(nsm_real y, nsm_real x, nsm_real a) { return nsm_add(y, nsm_mul(a, nsm_sub(x, y))); }

/* The high-pass and the mean square of joint j's torque, sampled every other tick (at 500 Hz: the
 * band of interest, 20 .. 250 Hz, fits); hp_c and a are for that period. */
static void update_joint(nsm_loopmon *m, unsigned j, nsm_real tau)
{
    /* first-order high-pass; its first sample only takes the torque (no step from zero) */
    nsm_real hp = m->ticks < 2u ? 0 : nsm_mul(m->hp_c, nsm_add(m->hp[j], nsm_sub(tau, m->tau_prev[j])));
    m->hp[j] = hp;
    m->tau_prev[j] = tau;
    m->ms[j] = lowpass(m->ms[j], nsm_mul(hp, hp), m->a);
}

/* Half of the work in each tick (the worst tick is what the 1 ms budget sees): joint 1 and the
 * saturation duty on even ticks, joint 2 and the error on odd ones; each filter at 500 Hz. */
static void update_filters(nsm_loopmon *m, const nsm_vec2 *tau_Nm, const nsm_vec2 *dx_m)
{
    if ((m->ticks & 1u) == 0u) {
        int sat = nsm_abs(tau_Nm->v[0]) >= m->sat_Nm[0] || nsm_abs(tau_Nm->v[1]) >= m->sat_Nm[1];
        update_joint(m, 0u, tau_Nm->v[0]);
        m->duty = lowpass(m->duty, sat ? NSM_ONE : 0, m->a);
    } else {
        /* the larger component of the error, mm (within sqrt(2) of |X - X_d|: one product less) */
        nsm_real e = nsm_mul(nsm_max(nsm_abs(dx_m->v[0]), nsm_abs(dx_m->v[1])), NSM_R(1000.0f));
        update_joint(m, 1u, tau_Nm->v[1]);
        m->err_ms = lowpass(m->err_ms, nsm_mul(e, e), m->a);
    }
}

nsm_fault nsm_loopmon_step(nsm_loopmon *m, const nsm_loopmon_config *c, const nsm_vec2 *tau_Nm, const nsm_vec2 *dx_m)
{
    update_filters(m, tau_Nm, dx_m);
    if (m->ticks < UINT32_MAX) m->ticks++;
    if (m->ticks <= c->settle_ticks) return NSM_FAULT_NONE;
    if (c->sat_duty_max > 0 && m->duty > c->sat_duty_max) return NSM_FAULT_TORQUE_SATURATION;
    if (c->osc_max_frac > 0 && (m->ms[0] > m->osc_ms_max[0] || m->ms[1] > m->osc_ms_max[1]))
        return NSM_FAULT_OSCILLATION;
    if (m->err_ms < m->err_min_ms) m->err_min_ms = m->err_ms;
    if (c->div_ratio > 0 && m->err_ms > nsm_max(m->floor_ms, nsm_mul(m->ratio2, m->err_min_ms)))
        return NSM_FAULT_TRACKING_DIVERGED;
    return NSM_FAULT_NONE;
}
