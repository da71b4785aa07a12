/* Tuning benchmark: runs the NSMC law (this build's variant) against the
 * analytic arm for a list of Jacobian scale factors and prints the tracking
 * metrics, one line per factor. Driven by scripts/tune_search.py (`make tune`).
 *
 * usage: tune [kd1 kd2 alpha ki kappa gamma lambda sigma_smooth [cpr [law]]]
 *        KS=0.1,1,1.9 (environment) selects the factors; no gains: the tuned preset.
 *        REAL=1 models the CAN loop (quantised encoder, drive PLL, 1 tick delay); CPR, PLL, DELAY override it. */
#include <stdio.h>
#include <stdlib.h>

#include "closed_loop.h"
#include "test_util.h"

int main(int argc, char **argv)
{
    cl_scenario s;
    /* PRESET=0..4 (nsm_preset; default 2, tuned); FROM=s: metrics over t >= FROM (default 1) */
    cl_default(&s, getenv("PRESET") != NULL ? (nsm_preset)atoi(getenv("PRESET")) : NSM_PRESET_TUNED);
    if (argc != 1 && argc < 9) {
        fprintf(stderr, "usage: %s [kd1 kd2 alpha ki kappa gamma lambda sigma_smooth [cpr [law]]]\n", argv[0]);
        return 2;
    }
    if (argc >= 9) {
        s.cfg.kd[0] = tu_r(atof(argv[1]));
        s.cfg.kd[1] = tu_r(atof(argv[2]));
        s.cfg.alpha[0] = s.cfg.alpha[1] = tu_r(atof(argv[3]));
        s.cfg.ki[0] = s.cfg.ki[1] = tu_r(atof(argv[4]));
        s.cfg.kappa = tu_r(atof(argv[5]));
        s.cfg.gamma = tu_r(atof(argv[6]));
        s.cfg.lambda = tu_r(atof(argv[7]));
        s.cfg.sigma_smooth = atoi(argv[8]);
    }
    /* REAL=1: the CAN loop (2^16 counts/turn, PLL 1000 rad/s, 1 tick delay); CPR, PLL, DELAY override */
    if (getenv("REAL") != NULL && atoi(getenv("REAL")) != 0) cl_set_realistic(&s);
    if (getenv("CPR") != NULL) s.cpr = strtoul(getenv("CPR"), NULL, 10);
    if (getenv("PLL") != NULL) s.pll_bw_rad_s = atof(getenv("PLL"));
    if (getenv("DELAY") != NULL) s.delay_ticks = atoi(getenv("DELAY"));
    if (getenv("MU") != NULL) s.cfg.gamma_norm = tu_r(atof(getenv("MU")));
    if (getenv("WMAX") != NULL) s.cfg.w_max = tu_r(atof(getenv("WMAX")));
    if (getenv("SMAX") != NULL) s.cfg.sigma_max_s = tu_r(atof(getenv("SMAX")));
    if (getenv("KD_ONLY") == NULL && argc >= 12) s.cfg.gamma_norm = tu_r(atof(argv[11]));
    if (argc > 9 && atol(argv[9]) >= 0) s.cpr = strtoul(argv[9], NULL, 10);
    if (argc > 10) s.cfg.law = (nsm_law)atoi(argv[10]);
    double ks[16] = {1.0, 0.1, 1.9};
    int nk = 3;
    const char *env = getenv("KS");
    if (env != NULL) {
        char *p = (char *)env;
        nk = 0;
        while (*p != '\0' && nk < 16) {
            ks[nk++] = strtod(p, &p);
            if (*p == ',') p++;
        }
    }
    s.duration_s = getenv("DUR") != NULL ? atof(getenv("DUR")) : 6.0;
    if (getenv("FROM") != NULL) s.metric_from_s = atof(getenv("FROM"));
    printf("# variant %s, preset %s, cpr %lu, pll %.0f rad/s, delay %d tick(s), %.0f s from 5 cm off, metrics over "
           "t >= %g s\n",
           NSM_VARIANT_NAME, nsm_ctrl_preset_name(s.cfg.law == NSM_LAW_NSMC ? (nsm_preset)(getenv("PRESET") ? atoi(getenv("PRESET")) : 2) : NSM_PRESET_TUNED),
           s.cpr, s.pll_bw_rad_s, s.delay_ticks, s.duration_s, s.metric_from_s);
    for (int i = 0; i < nk; i++) {
        cl_scenario t = s;
        cl_result r;
        cl_set_uncertainty(&t, ks[i]);
        if (cl_run(&t, &r) != 0) {
            printf("k=%.3f rejected\n", ks[i]);
            continue;
        }
        printf("k=%.3f rms_all=%.4fmm rms>%gs=%.4fmm max>%gs=%.4fmm tv=%.1f %.1f Nm/s peak=%.1f %.1f sat=%d err=%d\n",
               ks[i], r.rms_all_m * 1e3, s.metric_from_s, r.rms_after_m * 1e3, s.metric_from_s, r.max_after_m * 1e3,
               r.tv_Nm_s[0], r.tv_Nm_s[1],
               r.peak_tau_Nm[0], r.peak_tau_Nm[1], r.saturated_steps, r.ctrl_errors);
    }
    return 0;
}
