/* Configuration of the firmware application: defaults and validity check (see nsm_app_config.h). */
#include "nsm_app_config.h"

#include <stddef.h>
#include <string.h>

#include "nsm_err.h"
#include "nsm_proto.h"

void nsm_app_default_config(nsm_app_config *cfg)
{
    if (cfg == NULL) return;
    memset(cfg, 0, sizeof *cfg);
    (void)nsm_ctrl_preset(NSM_PRESET_TUNED, &cfg->ctrl);
    nsm_traj_paper_circle(&cfg->path);
    cfg->start_offset_m.v[0] = 0;
    cfg->start_offset_m.v[1] = 0;
    cfg->approach_us = 2000000u;
    cfg->hold_us = 500000u;
    cfg->laps = 0u;
    cfg->reset_weights_at_tracking = 0;
    cfg->tick_us = 1000u;
    cfg->heartbeat_timeout_ticks = 50u;
    cfg->feedback_timeout_ticks = 3u;
    cfg->feedback_hold_ticks = 1u;
    cfg->enable_timeout_ticks = 500u;
    cfg->status_period_ticks = 10u;
    cfg->telemetry_period_ticks = 10u;
    cfg->autostart = 1;
    cfg->preset = (uint32_t)NSM_PRESET_TUNED;
    cfg->board_node = NSM_PROTO_BOARD_NODE;
    cfg->tx_frames_per_tick = 3u;
    cfg->error_passive_ticks = 100u;
    cfg->max_jump_rad = NSM_R(0.002);
    cfg->qd_max_rad_s = NSM_R(10.0);
    cfg->max_dqd_rad_s = NSM_R(1.0);
    cfg->vel_est_bw_rad_s = NSM_R(300.0);
    cfg->track_err_max_m = NSM_R(0.15);
    cfg->track_err_ticks = 200u;
    cfg->q_min_rad[0] = NSM_R(-3.1);
    cfg->q_max_rad[0] = NSM_R(3.1);
    cfg->q_min_rad[1] = NSM_R(-3.0);
    cfg->q_max_rad[1] = NSM_R(3.0);
    cfg->r_min_m = NSM_R(0.2);
    cfg->r_max_m = NSM_R(0.82);
    cfg->mon.settle_ticks = 1000u;
    cfg->mon.tau_s = NSM_R(0.2);
    cfg->mon.sat_duty_max = NSM_R(0.25);
    cfg->mon.osc_hp_hz = NSM_R(20.0);
    cfg->mon.osc_max_frac = NSM_R(0.25);
    cfg->mon.div_ratio = NSM_R(20.0);
    cfg->mon.div_floor_m = NSM_R(0.002);
}

static int finite_pos(nsm_real x) { return nsm_is_finite(x) && x > 0; }

/* Timeouts, periods and the TX budget (ticks). */
static int timing_valid(const nsm_app_config *c)
{
    if (c->tick_us == 0u || c->approach_us == 0u) return 0;
    if (c->heartbeat_timeout_ticks == 0u || c->feedback_timeout_ticks == 0u || c->enable_timeout_ticks == 0u)
        return 0;
    if (c->feedback_hold_ticks >= c->feedback_timeout_ticks || c->feedback_timeout_ticks >= UINT32_MAX - 1u) return 0;
    if (c->status_period_ticks == 0u || c->telemetry_period_ticks == 0u) return 0;
    if (c->tx_frames_per_tick < 2u) return 0; /* both torque frames must fit in every tick */
    if (c->autostart != 0 && c->autostart != 1) return 0;
    if (c->preset >= (uint32_t)NSM_PRESET_COUNT) return 0;
    /* the board's node: its own (never a drive's, 1 and 2), the one this build's codec uses */
    if (c->board_node != NSM_PROTO_BOARD_NODE) return 0;
    return c->error_passive_ticks != 0u;
}

/* Plausibility thresholds and the supervisor's tracking-error bound. */
static int thresholds_valid(const nsm_app_config *c)
{
    if (!finite_pos(c->max_jump_rad) || !finite_pos(c->qd_max_rad_s) || !finite_pos(c->max_dqd_rad_s)) return 0;
    if (!finite_pos(c->vel_est_bw_rad_s)) return 0;
    if (!nsm_loopmon_config_ok(&c->mon)) return 0;
    return nsm_is_finite(c->track_err_max_m) && c->track_err_max_m >= 0 && c->track_err_max_m <= NSM_R(10.0);
}

/* Path, laps, and the per-joint limits (rad, N*m) and the workspace annulus (m). */
static int path_and_limits_valid(const nsm_app_config *c)
{
    unsigned i;
    if (c->path.kind != NSM_TRAJ_HOLD && c->path.kind != NSM_TRAJ_MOVE && c->path.kind != NSM_TRAJ_CIRCLE &&
        c->path.kind != NSM_TRAJ_LINE)
        return 0;
    if (c->laps > 0u && c->path.duration_us == 0u) return 0;
    if (c->reset_weights_at_tracking != 0 && c->reset_weights_at_tracking != 1) return 0;
    for (i = 0; i < 2u; i++) {
        if (!nsm_is_finite(c->q_min_rad[i]) || !nsm_is_finite(c->q_max_rad[i])) return 0;
        if (!(c->q_min_rad[i] < c->q_max_rad[i])) return 0;
        if (!nsm_is_finite(c->start_offset_m.v[i])) return 0;
        if (c->ctrl.tau_max_Nm[i] > nsm_from_int(NSM_PROTO_TORQUE_MAX_NM)) return 0; /* not sendable */
    }
    if (!nsm_is_finite(c->r_min_m) || !nsm_is_finite(c->r_max_m)) return 0;
    return c->r_min_m >= 0 && c->r_min_m < c->r_max_m;
}

int nsm_app_config_check(const nsm_app_config *cfg)
{
    if (cfg == NULL) return NSM_ERR_ARG;
    if (!(timing_valid(cfg) && thresholds_valid(cfg) && path_and_limits_valid(cfg))) return NSM_ERR_CONFIG;
    return nsm_app_path_reason(cfg, NULL) == NSM_PATH_OK ? NSM_OK : NSM_ERR_CONFIG;
}

int nsm_app_config_check_unscanned(const nsm_app_config *cfg, nsm_traj *tr, nsm_path_limits *lim, nsm_path_reason *why)
{
    nsm_path_reason r;
    if (cfg == NULL || tr == NULL || lim == NULL || why == NULL) return NSM_ERR_ARG;
    *why = NSM_PATH_OK;
    if (!(timing_valid(cfg) && thresholds_valid(cfg) && path_and_limits_valid(cfg))) return NSM_ERR_CONFIG;
    if (cfg->user_path.type == NSM_PATH_DEFAULT) return NSM_OK;
    r = nsm_path_build(&cfg->user_path, tr);
    if (r != NSM_PATH_OK) {
        *why = r;
        return NSM_ERR_CONFIG;
    }
    nsm_app_path_limits(cfg, lim);
    return NSM_OK;
}

nsm_path_reason nsm_app_config_path_refusal(const nsm_app_config *cfg)
{
    if (cfg == NULL || !(timing_valid(cfg) && thresholds_valid(cfg) && path_and_limits_valid(cfg))) return NSM_PATH_OK;
    return nsm_app_path_reason(cfg, NULL);
}

static nsm_real ratio_dev(nsm_real est, nsm_real nom)
{
    return nom > 0 ? nsm_abs(nsm_sub(NSM_ONE, nsm_div(est, nom))) : NSM_ONE;
}

void nsm_app_path_limits(const nsm_app_config *cfg, nsm_path_limits *lim)
{
    unsigned i;
    lim->geom = cfg->ctrl.geom_nominal;
    /* a path keeps off the WORKSPACE_LIMIT annulus (docs/design.md, "The speed envelope of a path") */
    lim->r_min_m = nsm_add(cfg->r_min_m, NSM_R(NSM_PATH_R_MARGIN_IN_M));
    lim->r_max_m = nsm_sub(cfg->r_max_m, NSM_R(NSM_PATH_R_MARGIN_OUT_M));
    for (i = 0; i < 2u; i++) {
        lim->q_min_rad[i] = cfg->q_min_rad[i];
        lim->q_max_rad[i] = cfg->q_max_rad[i];
        /* the paper's law holds |1 - k| a_i = K_i tanh(lambda S_e) with S_e = alpha_i e: within the error
         * NSM_PATH_E_MAX_M only while |1 - k| a_i < K_i tanh(lambda alpha_i e_max); with the online scale estimate
         * k^ the mismatch is learned away and K_i need only cover it until then (docs/design.md, "The speed
         * envelope of a path") */
        lim->ki_full_m_s2[i] = cfg->ctrl.ki[i];
        lim->e_max_gain[i] = cfg->ctrl.khat_rate > 0
                                 ? 0
                                 : nsm_mul(nsm_mul(cfg->ctrl.lambda, cfg->ctrl.alpha[i]), NSM_R(NSM_PATH_E_MAX_M));
        lim->ki_m_s2[i] = cfg->ctrl.khat_rate > 0 ? cfg->ctrl.ki[i]
                                                  : nsm_mul(cfg->ctrl.ki[i], nsm_tanh(lim->e_max_gain[i]));
        lim->tau_max_Nm[i] = cfg->ctrl.tau_max_Nm[i];
    }
    lim->inertia_kgm2[0] = NSM_R(NSM_PATH_INERTIA_A);
    lim->inertia_kgm2[1] = NSM_R(NSM_PATH_INERTIA_B);
    lim->inertia_kgm2[2] = NSM_R(NSM_PATH_INERTIA_D);
    lim->qd_max_rad_s = cfg->qd_max_rad_s;
    lim->k_max = nsm_max(nsm_div(cfg->ctrl.geom_est.l1_m, cfg->ctrl.geom_nominal.l1_m),
                         nsm_div(cfg->ctrl.geom_est.l2_m, cfg->ctrl.geom_nominal.l2_m));
    lim->kd_Nms_rad[0] = cfg->ctrl.kd[0];
    lim->kd_Nms_rad[1] = cfg->ctrl.kd[1];
    lim->sqrt_ab_1_s = nsm_sqrt(nsm_mul(cfg->ctrl.alpha[0], nsm_mul(cfg->ctrl.ki[0], cfg->ctrl.lambda)));
    lim->k_dev = nsm_max(ratio_dev(cfg->ctrl.geom_est.l1_m, cfg->ctrl.geom_nominal.l1_m),
                         ratio_dev(cfg->ctrl.geom_est.l2_m, cfg->ctrl.geom_nominal.l2_m));
    lim->envelope = cfg->ctrl.law == NSM_LAW_NSMC;
}

nsm_path_reason nsm_app_path_reason(const nsm_app_config *cfg, nsm_traj *tr)
{
    nsm_traj seg;
    nsm_path_limits lim;
    nsm_path_reason r;
    if (cfg == NULL) return NSM_PATH_BAD_ARG;
    if (cfg->user_path.type == NSM_PATH_DEFAULT) return NSM_PATH_OK;
    r = nsm_path_build(&cfg->user_path, &seg);
    if (r != NSM_PATH_OK) return r;
    nsm_app_path_limits(cfg, &lim);
    r = nsm_path_check(&seg, &lim);
    if (r == NSM_PATH_OK && tr != NULL) *tr = seg;
    return r;
}
