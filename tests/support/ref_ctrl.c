/* Double-precision reference of the Theorem 2 step (see ref_ctrl.h). */
#include "ref_ctrl.h"

#include <math.h>

static double sgn(double x) { return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0); }

/* closed-form inverse of the 2-link Jacobian with lengths a, b */
static void jinv(double a, double b, const double q[2], double out[2][2])
{
    double s1 = sin(q[0]), c1 = cos(q[0]), s12 = sin(q[0] + q[1]), c12 = cos(q[0] + q[1]);
    double det = a * b * sin(q[1]);
    out[0][0] = b * c12 / det;
    out[0][1] = b * s12 / det;
    out[1][0] = -(a * c1 + b * c12) / det;
    out[1][1] = -(a * s1 + b * s12) / det;
}

void ref_ctrl_step(const ref_cfg *c, ref_state *s, const double q[2], const double qd[2], const double x_des[2],
                   const double xd_des[2], const double xdd_des[2], double dt, ref_out *o)
{
    double s1 = sin(q[0]), c1 = cos(q[0]), s12 = sin(q[0] + q[1]), c12 = cos(q[0] + q[1]);
    double x[2] = {c->l1 * c1 + c->l2 * c12, c->l1 * s1 + c->l2 * s12};
    double xd[2] = {-(c->l1 * s1 + c->l2 * s12) * qd[0] - c->l2 * s12 * qd[1],
                    (c->l1 * c1 + c->l2 * c12) * qd[0] + c->l2 * c12 * qd[1]};
    double dx[2], dxd[2];
    for (int i = 0; i < 2; i++) {
        dx[i] = x[i] - x_des[i];
        dxd[i] = xd[i] - xd_des[i];
        o->sx[i] = dxd[i] + c->alpha[i] * dx[i];
    }
    if (!s->started) {
        s->sd[0] = o->sx[0];
        s->sd[1] = o->sx[1];
        s->started = 1;
    } else {
        s->sd[0] *= exp(-c->kappa * dt);
        s->sd[1] *= exp(-c->kappa * dt);
    }
    double xr[2], xdd_cont[2], th[2];
    for (int i = 0; i < 2; i++) {
        o->se[i] = o->sx[i] - s->sd[i];
        th[i] = tanh(c->lambda * o->se[i]);
        xr[i] = xd_des[i] - c->alpha[i] * dx[i] + s->sd[i] - c->ki[i] * s->sigma[i];
        xdd_cont[i] = xdd_des[i] - c->alpha[i] * dxd[i] - c->kappa * s->sd[i] - c->ki[i] * th[i];
    }
    double ji[2][2];
    jinv(c->l1h, c->l2h, q, ji);
    /* d/dt of the inverse by a central difference along q + qd t (independent of the core's formula) */
    const double h = 1e-6;
    double qp[2] = {q[0] + qd[0] * h, q[1] + qd[1] * h}, qm[2] = {q[0] - qd[0] * h, q[1] - qd[1] * h};
    double jp[2][2], jm[2][2];
    jinv(c->l1h, c->l2h, qp, jp);
    jinv(c->l1h, c->l2h, qm, jm);
    double xin[2][4];
    for (int i = 0; i < 2; i++) {
        o->qr_dot[i] = ji[i][0] * xr[0] + ji[i][1] * xr[1];
        double jd0 = (jp[i][0] - jm[i][0]) / (2 * h), jd1 = (jp[i][1] - jm[i][1]) / (2 * h);
        o->qdd_cont[i] = ji[i][0] * xdd_cont[0] + ji[i][1] * xdd_cont[1] + jd0 * xr[0] + jd1 * xr[1];
        o->sq[i] = qd[i] - o->qr_dot[i];
        xin[i][0] = q[i];
        xin[i][1] = qd[i];
        xin[i][2] = o->qr_dot[i];
        xin[i][3] = o->qdd_cont[i];
        double y = 0;
        for (int k = 0; k < 4; k++) y += xin[i][k] * s->w[i][k];
        o->tau[i] = -c->kd[i] * o->sq[i] + y;
    }
    o->saturated = 0;
    for (int i = 0; i < 2; i++) {
        if (fabs(o->tau[i]) > c->tau_max[i]) {
            o->tau[i] = c->tau_max[i] * sgn(o->tau[i]);
            o->saturated = 1;
        }
    }
    if (!o->saturated) {
        for (int i = 0; i < 2; i++) {
            double n2 = 0;
            for (int k = 0; k < 4; k++) n2 += xin[i][k] * xin[i][k];
            double den = 1.0 + c->gamma_norm * n2;
            for (int k = 0; k < 4; k++) s->w[i][k] -= c->gamma * xin[i][k] * o->sq[i] * dt / den;
            s->sigma[i] += (c->sigma_smooth ? th[i] : sgn(o->se[i])) * dt;
        }
    }
}
