/* Test tool: one NSMC step (nsm_ctrl_step, this build's variant) per input line, so that a test can
 * run the float and the fixed build on the same inputs and compare their torques
 * (tests/python/test_ctrl_fixed_vs_float.py). Built by the Makefile as build/host-{float,fixed}/ctrl_io.
 *
 * usage: ctrl_io [PRESET]   (tuned, robust, paper-a, paper-b; default tuned)
 * stdin, one state per line, 27 numbers (SI units; '#' lines are skipped):
 *   l1 l2 l1h l2h  q1 q2  qd1 qd2  xd1 xd2  vd1 vd2  ad1 ad2  sd1 sd2  sigma1 sigma2  w1[0..3]  w2[0..3]  dt_us
 *   nominal and estimated link lengths m (the preset's gains with these lengths; Jh = J(q; l1h, l2h));
 *   q rad, qd rad/s; desired X m, Xdot m/s, Xddot m/s^2; S_d m/s; sigma s; ADALINE weights; tick us.
 *   Lengths that are multiples of 2^-16 m are held exactly by both builds.
 * stdout, one line per state: "rc tau1 tau2 flags" (tau in N*m, %.9g). The torque limits are set to
 * 30000 N*m so that unsaturated torques are compared (clamp them to the drives' limits afterwards).
 * Exit status 0, or 2 on a malformed line or an unknown preset. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nsm_ctrl.h"
#include "nsm_err.h"
#include "test_util.h"

enum { N_FIELDS = 27, LINE_MAX_CHARS = 2048 };

static int preset_of(const char *name, nsm_preset *p)
{
    for (int i = 0; i < (int)NSM_PRESET_COUNT; i++) {
        if (strcmp(name, nsm_ctrl_preset_name((nsm_preset)i)) == 0) {
            *p = (nsm_preset)i;
            return 0;
        }
    }
    return -1;
}

int main(int argc, char **argv)
{
    static nsm_ctrl c; /* static: no large stack frame */
    static char line[LINE_MAX_CHARS];
    nsm_preset preset = NSM_PRESET_TUNED;
    if (argc > 2 || (argc == 2 && preset_of(argv[1], &preset) != 0)) {
        fprintf(stderr, "usage: %s [tuned|robust|paper-a|paper-b] < states\n", argv[0]);
        return 2;
    }
    nsm_ctrl_config cfg;
    (void)nsm_ctrl_preset(preset, &cfg);
    cfg.tau_max_Nm[0] = cfg.tau_max_Nm[1] = tu_r(30000.0);
    double geom_now[4] = {-1.0, -1.0, -1.0, -1.0};
    long lineno = 0;
    while (fgets(line, sizeof line, stdin) != NULL) {
        lineno++;
        if (line[0] == '#' || line[0] == '\n') continue;
        double f[N_FIELDS];
        char *p = line;
        for (int i = 0; i < N_FIELDS; i++) {
            char *end;
            f[i] = strtod(p, &end);
            if (end == p) {
                fprintf(stderr, "ctrl_io: line %ld: %d numbers expected, got %d\n", lineno, N_FIELDS, i);
                return 2;
            }
            p = end;
        }
        if (memcmp(geom_now, f, sizeof geom_now) != 0) { /* another arm: re-initialise */
            memcpy(geom_now, f, sizeof geom_now);
            cfg.geom_nominal.l1_m = tu_r(f[0]);
            cfg.geom_nominal.l2_m = tu_r(f[1]);
            cfg.geom_est.l1_m = tu_r(f[2]);
            cfg.geom_est.l2_m = tu_r(f[3]);
            if (nsm_ctrl_init(&c, &cfg) != NSM_OK) {
                fprintf(stderr, "ctrl_io: line %ld: configuration rejected\n", lineno);
                return 2;
            }
        }
        nsm_meas m;
        nsm_traj_sample r;
        nsm_ctrl_out o;
        c.started = 1; /* past t0: S_d is the state given */
        for (int i = 0; i < 2; i++) {
            m.q_rad.v[i] = nsm_acc_from_double(f[4 + i]);
            m.qd_rad_s.v[i] = tu_r(f[6 + i]);
            r.x_m.v[i] = nsm_acc_from_double(f[8 + i]);
            r.xd_m_s.v[i] = tu_r(f[10 + i]);
            r.xdd_m_s2.v[i] = tu_r(f[12 + i]);
            c.sd[i] = nsm_acc_from_double(f[14 + i]);
            c.sigma[i] = nsm_acc_from_double(f[16 + i]);
            for (int j = 0; j < NSM_ADALINE_INPUTS; j++) c.w[i][j] = nsm_acc_from_double(f[18 + 4 * i + j]);
        }
        if (!(f[26] >= 1.0 && f[26] <= 1e6)) {
            fprintf(stderr, "ctrl_io: line %ld: dt_us out of [1, 1e6]\n", lineno);
            return 2;
        }
        int rc = nsm_ctrl_step(&c, &m, &r, (uint32_t)f[26], &o);
        printf("%d %.9g %.9g %u\n", rc, tu_d(o.tau_Nm.v[0]), tu_d(o.tau_Nm.v[1]), o.flags);
    }
    return 0;
}
