/* Supervision: drive, output and bus checks of the application (see nsm_super.h). */
#include "nsm_super.h"

static uint32_t sat_inc(uint32_t v) { return v == UINT32_MAX ? v : v + 1u; }

void nsm_super_init(nsm_super *s, const nsm_app_config *cfg)
{
    s->track_err2_max = nsm_mul(cfg->track_err_max_m, cfg->track_err_max_m);
    s->r2_min = nsm_mul(cfg->r_min_m, cfg->r_min_m);
    s->r2_max = nsm_mul(cfg->r_max_m, cfg->r_max_m);
    s->track_err_age = 0u;
    s->error_passive_age = 0u;
}

int nsm_super_drive_ready(const nsm_app_config *cfg, const nsm_link_drive *d)
{
    return d->hb_new && d->hb_age_ticks <= cfg->heartbeat_timeout_ticks && d->hb.axis_error == 0u && d->enc_seen
        && d->enc_age_ticks <= cfg->feedback_timeout_ticks;
}

static int joint_ok(const nsm_app_config *cfg, const nsm_link_drive *d, unsigned idx)
{
    nsm_real q = nsm_acc_to_real(d->enc.pos_rad);
    return q >= cfg->q_min_rad[idx] && q <= cfg->q_max_rad[idx];
}

/* The checks of the controlled states only, after the common ones. */
static nsm_fault controlled_fault(const nsm_app_config *cfg, const nsm_link_drive *d, unsigned idx)
{
    if (d->enc_beyond_limit) return NSM_FAULT_JOINT_LIMIT;
    if (d->enc_age_ticks > cfg->feedback_timeout_ticks)
        return d->enc_replays > 0u ? NSM_FAULT_FEEDBACK_STALE : NSM_FAULT_FEEDBACK_TIMEOUT;
    if (d->enc_age_ticks == 0u && !joint_ok(cfg, d, idx)) return NSM_FAULT_JOINT_LIMIT; /* every new sample */
    return NSM_FAULT_NONE;
}

static nsm_fault drive_fault(const nsm_app_config *cfg, const nsm_link_drive *d, unsigned idx, int controlled)
{
    if (d->hb_age_ticks > cfg->heartbeat_timeout_ticks) return NSM_FAULT_HEARTBEAT_TIMEOUT;
    if (d->hb.axis_error != 0u) return NSM_FAULT_DRIVE_ERROR;
    if (controlled && d->hb.axis_state != NSM_AXIS_STATE_CLOSED_LOOP_CONTROL) return NSM_FAULT_DRIVE_LEFT_CLOSED_LOOP;
    if (d->enc_bad) return NSM_FAULT_BAD_MEASUREMENT;
    if (d->enc_overspeed) return NSM_FAULT_OVERSPEED;
    return controlled ? controlled_fault(cfg, d, idx) : NSM_FAULT_NONE;
}

nsm_fault nsm_super_drive_fault(const nsm_app_config *cfg, const nsm_link_drive *d, unsigned idx, int controlled)
{
    return drive_fault(cfg, d, idx, controlled);
}

nsm_fault nsm_super_drives_fault(const nsm_app_config *cfg, const nsm_link_drive drive[2], int controlled,
                                 unsigned *idx)
{
    unsigned i;
    for (i = 0; i < 2u; i++) {
        nsm_fault code = drive_fault(cfg, &drive[i], i, controlled);
        if (code != NSM_FAULT_NONE) {
            *idx = i;
            return code;
        }
    }
    return NSM_FAULT_NONE;
}

/* Supervisor of a diverging loop (a limit cycle at the torque limits stays inside the workspace):
 * 1 once |X - X_d| has been above track_err_max_m for more than track_err_ticks steps in a row. */
static int tracking_error_too_long(nsm_super *s, const nsm_app_config *cfg, const nsm_vec2 *dx_m)
{
    nsm_real e2;
    if (cfg->track_err_max_m == 0) return 0;
    e2 = nsm_add(nsm_mul(dx_m->v[0], dx_m->v[0]), nsm_mul(dx_m->v[1], dx_m->v[1]));
    s->track_err_age = e2 > s->track_err2_max ? sat_inc(s->track_err_age) : 0u;
    return s->track_err_age > cfg->track_err_ticks;
}

nsm_fault nsm_super_output_fault(nsm_super *s, const nsm_app_config *cfg, const nsm_ctrl_out *out)
{
    nsm_real r2 = nsm_add(nsm_mul(out->x_m.v[0], out->x_m.v[0]), nsm_mul(out->x_m.v[1], out->x_m.v[1]));
    if (!(r2 >= s->r2_min && r2 <= s->r2_max)) return NSM_FAULT_WORKSPACE_LIMIT;
    if (tracking_error_too_long(s, cfg, &out->dx_m)) return NSM_FAULT_TRACKING_ERROR;
    return NSM_FAULT_NONE;
}

void nsm_super_track_restart(nsm_super *s) { s->track_err_age = 0u; }
