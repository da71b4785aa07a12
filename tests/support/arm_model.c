/* Analytic 2-link arm model for the closed-loop tests (see arm_model.h). */
#include "arm_model.h"

#include <math.h>

void arm_model_table1(arm_params *p)
{
    p->m1_kg = 8.0;
    p->m2_kg = 5.0;
    p->l1_m = 0.5;
    p->l2_m = 0.35;
    p->lc1_m = 0.19;
    p->lc2_m = 0.12;
    p->i1_kgm2 = 0.02;
    p->i2_kgm2 = 0.16;
    p->g_m_s2 = 0.0;
    p->visc_Nms[0] = p->visc_Nms[1] = 0.0;
    p->payload_kg = 0.0;
}

void arm_model_terms(const arm_params *p, const double q[2], const double qd[2], double h[2][2], double cqd[2],
                     double g[2])
{
    /* link 2 with the payload: mass m2 + mp, COM shifted toward the tip */
    double m2 = p->m2_kg + p->payload_kg;
    double lc2 = (p->m2_kg * p->lc2_m + p->payload_kg * p->l2_m) / m2;
    double i2 = p->i2_kgm2 + p->m2_kg * (p->lc2_m - lc2) * (p->lc2_m - lc2) +
                p->payload_kg * (p->l2_m - lc2) * (p->l2_m - lc2);
    double c2 = cos(q[1]), s2 = sin(q[1]);
    double a = p->m1_kg * p->lc1_m * p->lc1_m + p->i1_kgm2 + m2 * (p->l1_m * p->l1_m + lc2 * lc2) + i2;
    double b = m2 * p->l1_m * lc2;
    double d = m2 * lc2 * lc2 + i2;
    h[0][0] = a + 2.0 * b * c2;
    h[0][1] = h[1][0] = d + b * c2;
    h[1][1] = d;
    double hh = -b * s2;
    cqd[0] = hh * qd[1] * qd[0] + hh * (qd[0] + qd[1]) * qd[1];
    cqd[1] = -hh * qd[0] * qd[0];
    double c1 = cos(q[0]), c12 = cos(q[0] + q[1]);
    g[0] = (p->m1_kg * p->lc1_m + m2 * p->l1_m) * p->g_m_s2 * c1 + m2 * lc2 * p->g_m_s2 * c12;
    g[1] = m2 * lc2 * p->g_m_s2 * c12;
}

static void deriv(const arm_params *p, const double x[4], const double tau[2], double dx[4])
{
    double h[2][2], cqd[2], g[2];
    arm_model_terms(p, x, x + 2, h, cqd, g);
    double r0 = tau[0] - cqd[0] - g[0] - p->visc_Nms[0] * x[2];
    double r1 = tau[1] - cqd[1] - g[1] - p->visc_Nms[1] * x[3];
    double det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = (h[1][1] * r0 - h[0][1] * r1) / det;
    dx[3] = (-h[1][0] * r0 + h[0][0] * r1) / det;
}

void arm_model_step(const arm_params *p, arm_state *s, const double tau[2], double dt_s, int n)
{
    double x[4] = {s->q[0], s->q[1], s->qd[0], s->qd[1]};
    double h = dt_s / (double)n;
    for (int it = 0; it < n; it++) {
        double k1[4], k2[4], k3[4], k4[4], t[4];
        deriv(p, x, tau, k1);
        for (int i = 0; i < 4; i++) t[i] = x[i] + 0.5 * h * k1[i];
        deriv(p, t, tau, k2);
        for (int i = 0; i < 4; i++) t[i] = x[i] + 0.5 * h * k2[i];
        deriv(p, t, tau, k3);
        for (int i = 0; i < 4; i++) t[i] = x[i] + h * k3[i];
        deriv(p, t, tau, k4);
        for (int i = 0; i < 4; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    s->q[0] = x[0];
    s->q[1] = x[1];
    s->qd[0] = x[2];
    s->qd[1] = x[3];
}

void arm_model_fk(const arm_params *p, const double q[2], double x[2])
{
    x[0] = p->l1_m * cos(q[0]) + p->l2_m * cos(q[0] + q[1]);
    x[1] = p->l1_m * sin(q[0]) + p->l2_m * sin(q[0] + q[1]);
}

int arm_model_ik(const arm_params *p, const double x[2], double q[2])
{
    double r2 = x[0] * x[0] + x[1] * x[1];
    double c2 = (r2 - p->l1_m * p->l1_m - p->l2_m * p->l2_m) / (2.0 * p->l1_m * p->l2_m);
    if (c2 < -1.0 || c2 > 1.0) return 0;
    q[1] = acos(c2);
    q[0] = atan2(x[1], x[0]) - atan2(p->l2_m * sin(q[1]), p->l1_m + p->l2_m * cos(q[1]));
    return 1;
}

double arm_model_energy(const arm_params *p, const arm_state *s)
{
    double h[2][2], cqd[2], g[2];
    arm_model_terms(p, s->q, s->qd, h, cqd, g);
    double ke = 0.5 * (h[0][0] * s->qd[0] * s->qd[0] + 2.0 * h[0][1] * s->qd[0] * s->qd[1] +
                       h[1][1] * s->qd[1] * s->qd[1]);
    double m2 = p->m2_kg + p->payload_kg;
    double lc2 = (p->m2_kg * p->lc2_m + p->payload_kg * p->l2_m) / m2;
    double pe = p->g_m_s2 * (p->m1_kg * p->lc1_m * sin(s->q[0]) +
                             m2 * (p->l1_m * sin(s->q[0]) + lc2 * sin(s->q[0] + s->q[1])));
    return ke + pe;
}
