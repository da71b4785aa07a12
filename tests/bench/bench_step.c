/* Host-native cost of one controller step (this build's variant): runs
 * nsm_ctrl_step N times over states of the circle task and prints ns per
 * step. `make bench-native` compares it with a numpy implementation. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "nsm_ctrl.h"
#include "test_util.h"

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000000L;
    static nsm_ctrl c;
    nsm_ctrl_config cfg;
    nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg);
    cfg.geom_est.l1_m = tu_r(0.05);
    cfg.geom_est.l2_m = tu_r(0.035);
    if (nsm_ctrl_init(&c, &cfg) != 0) return 1;
    nsm_traj circle;
    nsm_traj_paper_circle(&circle);
    /* 1000 precomputed measurement/reference pairs along the circle */
    enum { M = 1000 };
    static nsm_meas meas[M];
    static nsm_traj_sample ref[M];
    for (int k = 0; k < M; k++) {
        nsm_traj_eval(&circle, (uint64_t)k * 2500u, &ref[k]);
        double x = nsm_acc_to_double(ref[k].x_m.v[0]) + 1e-4, y = nsm_acc_to_double(ref[k].x_m.v[1]);
        double r2 = x * x + y * y, q2 = acos((r2 - 0.25 - 0.1225) / 0.35);
        double q1 = atan2(y, x) - atan2(0.35 * sin(q2), 0.5 + 0.35 * cos(q2));
        meas[k].q_rad.v[0] = nsm_acc_from_double(q1);
        meas[k].q_rad.v[1] = nsm_acc_from_double(q2);
        meas[k].qd_rad_s.v[0] = tu_r(0.3 * cos(k * 0.01));
        meas[k].qd_rad_s.v[1] = tu_r(-0.4 * sin(k * 0.01));
    }
    nsm_ctrl_out o;
    double sink = 0;
    struct timespec t0, t1;
    (void)timespec_get(&t0, TIME_UTC); /* C11; the benchmark runs far longer than clock steps matter */
    for (long i = 0; i < n; i++) {
        (void)nsm_ctrl_step(&c, &meas[i % M], &ref[i % M], 1000u, &o);
        sink += tu_d(o.tau_Nm.v[0]);
    }
    (void)timespec_get(&t1, TIME_UTC);
    double ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n;
    printf("%s %.1f ns/step (%ld steps, checksum %.3g)\n", NSM_VARIANT_NAME, ns, n, sink);
    return 0;
}
