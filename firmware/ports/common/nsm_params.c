/* Named parameter set of the host ports (see nsm_params.h). */
#include "nsm_params.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef enum {
    K_REAL,      /* nsm_real field */
    K_U32,       /* uint32_t field (value * scale, rounded) */
    K_INT,       /* int field */
    K_LAW,       /* nsm_law field */
    K_PRESET,    /* no field: reloads the gains */
    K_EST_SCALE  /* no field: sets l1_est, l2_est */
} kind;

typedef struct {
    const char *name;
    const char *unit;
    const char *help;
    kind k;
    size_t off;   /* offset of the field in nsm_app_config */
    double scale; /* field = value * scale (K_U32) */
    double lo, hi;
    int lo_open;  /* 1: lo itself is rejected */
    int integer;  /* 1: the value must be an integer */
    int gain;     /* 1: reloaded by preset */
} key;

#define OFF(member) offsetof(nsm_app_config, member)
#define REAL(n, u, h, m, lo, hi, open, g) {n, u, h, K_REAL, OFF(m), 1.0, lo, hi, open, 0, g}
#define U32(n, u, h, m, sc, lo, hi, open, integ) {n, u, h, K_U32, OFF(m), sc, lo, hi, open, integ, 0}

/* The order is the order of nsm_params.v, of enumeration and of --help-params. */
static const key keys[] = {
    {"preset", "1",
     "gain preset: 0 paper-a, 1 paper-b, 2 tuned, 3 robust, 4 envelope (reloads every gain and limit; "
     "keeps law, l*_est)",
     K_PRESET, 0, 1.0, 0, NSM_PRESET_COUNT - 1, 0, 1, 0},
    {"law", "1", "control law: 0 nsmc, 1 adaptive, 2 pd, 3 jt_pd", K_LAW, OFF(ctrl.law), 1.0, 0, 3, 0, 1, 0},
    REAL("kd1", "N*m*s/rad", "K_d, joint 1 damping on S_q", ctrl.kd[0], 0, 1e4, 0, 1),
    REAL("kd2", "N*m*s/rad", "K_d, joint 2 damping on S_q", ctrl.kd[1], 0, 1e4, 0, 1),
    REAL("alpha1", "1/s", "alpha, x position gain in S_x", ctrl.alpha[0], 0, 1e3, 0, 1),
    REAL("alpha2", "1/s", "alpha, y position gain in S_x", ctrl.alpha[1], 0, 1e3, 0, 1),
    REAL("ki1", "m/s^2", "K_i, x sliding-integral gain", ctrl.ki[0], 0, 1e3, 0, 1),
    REAL("ki2", "m/s^2", "K_i, y sliding-integral gain", ctrl.ki[1], 0, 1e3, 0, 1),
    REAL("kappa", "1/s", "kappa, decay rate of S_d", ctrl.kappa, 0, 1e3, 0, 1),
    REAL("gamma", "1", "Gamma, ADALINE learning rate", ctrl.gamma, 0, 1e4, 0, 1),
    REAL("gamma_norm", "1/unit^2", "mu of the normalised ADALINE update (1 + mu |x|^2), 0 = eq. 26 as printed",
         ctrl.gamma_norm, 0, 1e4, 0, 1),
    REAL("lambda", "s/m", "lambda, slope of tanh(lambda S_e)", ctrl.lambda, 0, 1e4, 1, 1),
    {"sigma_smooth", "1", "0: sigma' = sgn(S_e) (paper), 1: tanh(lambda S_e)", K_INT, OFF(ctrl.sigma_smooth), 1.0, 0, 1,
     0, 1, 1},
    {"est_scale", "1", "estimated link lengths = scale * nominal (0.5, 0.35 m), e.g. 0.1 or 1.9", K_EST_SCALE, 0, 1.0,
     0, 10, 1, 0, 0},
    REAL("l1_est", "m", "estimated length of link 1 (Jacobian estimate)", ctrl.geom_est.l1_m, 0, 10, 1, 0),
    REAL("l2_est", "m", "estimated length of link 2 (Jacobian estimate)", ctrl.geom_est.l2_m, 0, 10, 1, 0),
    REAL("tau_max1", "N*m", "torque limit, joint 1", ctrl.tau_max_Nm[0], 0, 1000, 1, 1),
    REAL("tau_max2", "N*m", "torque limit, joint 2", ctrl.tau_max_Nm[1], 0, 1000, 1, 1),
    REAL("sin_q2_min", "1", "singularity guard on |sin q2| of the estimated Jacobian", ctrl.sin_q2_min, 0, 0.99, 1, 1),
    REAL("w_max", "1", "box bound on each ADALINE weight", ctrl.w_max, 0, 3e4, 1, 1),
    REAL("sigma_max", "s", "bound on each component of sigma", ctrl.sigma_max_s, 0, 3e4, 1, 1),
    REAL("gamma_theta", "1", "Theorem 1 (law 1): regressor adaptation gain", ctrl.gamma_theta, 0, 1e4, 0, 1),
    REAL("theta_max", "1", "Theorem 1 (law 1): bound on each parameter estimate", ctrl.theta_max, 0, 3e4, 1, 1),
    REAL("kp_jt1", "N/m", "JT-PD (law 3): x stiffness", ctrl.kp_jt[0], 0, 3e4, 0, 1),
    REAL("kp_jt2", "N/m", "JT-PD (law 3): y stiffness", ctrl.kp_jt[1], 0, 3e4, 0, 1),
    REAL("kv_jt1", "N*s/m", "JT-PD (law 3): x damping", ctrl.kv_jt[0], 0, 3e4, 0, 1),
    REAL("kv_jt2", "N*s/m", "JT-PD (law 3): y damping", ctrl.kv_jt[1], 0, 3e4, 0, 1),
    REAL("khat_rate", "1/s", "rate of the online Jacobian-scale estimate k^ (0 = off: the paper's law)", ctrl.khat_rate,
         0, 100, 0, 1),
    REAL("khat_min", "1", "lower bound of k^", ctrl.khat_min, 0, 100, 1, 1),
    REAL("khat_max", "1", "upper bound of k^", ctrl.khat_max, 0, 100, 1, 1),
    {"learn_in_sat", "1", "1: the ADALINE keeps learning while a torque saturates (sigma, k^ frozen)", K_INT,
     OFF(ctrl.learn_in_sat), 1.0, 0, 1, 0, 1, 1},
    REAL("wa_max1", "N*m*s^2/rad", "bound on |w_13|, the qdd_cont weight of joint 1 (0 = w_max)", ctrl.wa_max[0], 0,
         3e4, 0, 1),
    REAL("wa_max2", "N*m*s^2/rad", "bound on |w_23|, the qdd_cont weight of joint 2 (0 = w_max)", ctrl.wa_max[1], 0,
         3e4, 0, 1),
    {"adaline_x0", "1", "the ADALINE's first input: 0 q_i (eq. 23), 1 cos q1 / cos(q1 + q2) (gravity shape)", K_INT,
     OFF(ctrl.adaline_x0), 1.0, 0, 1, 0, 1, 1},
    REAL("offset_x", "m", "approach target = path start + offset, x", start_offset_m.v[0], -1, 1, 0, 0),
    REAL("offset_y", "m", "approach target = path start + offset, y", start_offset_m.v[1], -1, 1, 0, 0),
    U32("approach_s", "s", "approach move duration", approach_us, 1e6, 0, 3600, 1, 0),
    U32("hold_s", "s", "hold before tracking (0 = none)", hold_us, 1e6, 0, 3600, 0, 0),
    U32("laps", "1", "path periods tracked before STOPPED (0 = forever)", laps, 1.0, 0, 1e6, 0, 1),
    {"reset_weights", "1", "1: W = 0 at tracking start, 0: keep the weights learned in the approach", K_INT,
     OFF(reset_weights_at_tracking), 1.0, 0, 1, 0, 1, 0},
    U32("tick_us", "us", "tick period = controller dt (the Linux port's timer period)", tick_us, 1.0, 100, 1e5, 0, 1),
    U32("feedback_timeout_ticks", "ticks", "encoder sample older than this faults (FEEDBACK_TIMEOUT)",
        feedback_timeout_ticks, 1.0, 1, 1e6, 0, 1),
    U32("feedback_hold_ticks", "ticks", "sample age up to which the last torque is re-sent (< feedback_timeout)",
        feedback_hold_ticks, 1.0, 0, 1e6, 0, 1),
    U32("heartbeat_timeout_ticks", "ticks", "heartbeat older than this faults while enabled", heartbeat_timeout_ticks,
        1.0, 1, 1e6, 0, 1),
    U32("enable_timeout_ticks", "ticks", "closed loop not reached within this faults (ENABLE_TIMEOUT)",
        enable_timeout_ticks, 1.0, 1, 1e6, 0, 1),
    U32("status_period_ticks", "ticks", "Board_Status (0x201) period", status_period_ticks, 1.0, 1, 1e6, 0, 1),
    U32("telemetry_period_ticks", "ticks", "Board_Telemetry (0x202) period", telemetry_period_ticks, 1.0, 1, 1e6, 0, 1),
    REAL("q1_min", "rad", "joint 1 lower limit (JOINT_LIMIT fault)", q_min_rad[0], -10, 10, 0, 0),
    REAL("q1_max", "rad", "joint 1 upper limit", q_max_rad[0], -10, 10, 0, 0),
    REAL("q2_min", "rad", "joint 2 lower limit (relative to link 1)", q_min_rad[1], -10, 10, 0, 0),
    REAL("q2_max", "rad", "joint 2 upper limit", q_max_rad[1], -10, 10, 0, 0),
    REAL("r_min", "m", "workspace: smallest |X| of the end effector (WORKSPACE_LIMIT fault)", r_min_m, 0, 2, 0, 0),
    REAL("r_max", "m", "workspace: largest |X| of the end effector", r_max_m, 0, 2, 1, 0),
    REAL("max_jump", "rad", "plausibility: largest |dq - qd dt| between consecutive samples (BAD_MEASUREMENT)",
         max_jump_rad, 0, 1, 1, 0),
    REAL("qd_max", "rad/s", "speed limit: largest joint speed (OVERSPEED fault)", qd_max_rad_s, 0, 1000, 1, 0),
    REAL("track_err_max", "m", "supervisor: largest |X - X_d| (TRACKING_ERROR after track_err_ticks; 0 = off)",
         track_err_max_m, 0, 10, 0, 0),
    U32("track_err_ticks", "ticks", "supervisor: steps in a row above track_err_max before TRACKING_ERROR",
        track_err_ticks, 1.0, 0, 1e6, 0, 1),
    REAL("max_dqd", "rad/s", "plausibility: largest speed change between consecutive samples (BAD_MEASUREMENT)",
         max_dqd_rad_s, 0, 1000, 1, 0),
    REAL("vel_bw", "rad/s", "bandwidth of the drives' velocity estimate (PLL): the order check allows for its lag",
         vel_est_bw_rad_s, 0, 1e6, 1, 0),
    U32("mon_settle_ticks", "ticks", "loop monitor: tracking ticks before its checks arm", mon.settle_ticks, 1.0, 0,
        1e7, 0, 1),
    REAL("mon_tau", "s", "loop monitor: time constant of its filters", mon.tau_s, 0, 100, 1, 0),
    REAL("sat_duty_max", "1", "loop monitor: largest filtered torque-saturation duty (TORQUE_SATURATION; 0 = off)",
         mon.sat_duty_max, 0, 1, 0, 0),
    REAL("osc_hp_hz", "Hz", "loop monitor: corner of the torque high-pass (the oscillation band)", mon.osc_hp_hz, 0,
         499, 1, 0),
    REAL("osc_max_frac", "1", "loop monitor: largest high-band torque RMS / torque limit (OSCILLATION; 0 = off)",
         mon.osc_max_frac, 0, 10, 0, 0),
    REAL("div_ratio", "1", "loop monitor: largest error / converged error (TRACKING_DIVERGED; 0 = off)", mon.div_ratio,
         0, 1e4, 0, 0),
    REAL("div_floor", "m", "loop monitor: the divergence threshold is never below this", mon.div_floor_m, 0, 10, 0, 0),
};

_Static_assert(sizeof keys / sizeof keys[0] == NSM_PARAMS_COUNT, "NSM_PARAMS_COUNT must match the key table");

static const char *const law_names[] = {"nsmc", "adaptive", "pd", "jt_pd"};

static void set_err(nsm_params *p, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    (void)vsnprintf(p->err, sizeof p->err, fmt, ap);
    va_end(ap);
}

static int find(const char *name)
{
    if (name == NULL) return -1;
    for (int i = 0; i < NSM_PARAMS_COUNT; i++) {
        if (strcmp(keys[i].name, name) == 0) return i;
    }
    return -1;
}

static void *field(nsm_app_config *cfg, const key *k) { return (char *)cfg + k->off; }

/* The shortest decimal that converts back to the same nsm_real: defaults read as 0.9, not 0.899994
 * (Q15.16) or 0.899999976 (float), and re-applying them changes nothing. */
static double nice_real(nsm_real raw)
{
    char buf[40];
    for (int prec = 1; prec <= 17; prec++) {
        double d;
        (void)snprintf(buf, sizeof buf, "%.*g", prec, (double)nsm_to_float(raw));
        d = strtod(buf, NULL);
        if (nsm_from_float((float)d) == raw) return d;
    }
    return (double)nsm_to_float(raw);
}

static double read_field(const nsm_app_config *cfg, const key *k)
{
    const char *base = (const char *)cfg + k->off;
    switch (k->k) {
    case K_REAL: return nice_real(*(const nsm_real *)(const void *)base);
    case K_U32: return (double)*(const uint32_t *)(const void *)base / k->scale;
    case K_INT: return (double)*(const int *)(const void *)base;
    case K_LAW: return (double)*(const nsm_law *)(const void *)base;
    case K_PRESET:
    case K_EST_SCALE:
    default: return 0.0;
    }
}

static void write_field(nsm_app_config *cfg, const key *k, double v)
{
    void *f = field(cfg, k);
    switch (k->k) {
    case K_REAL: *(nsm_real *)f = nsm_from_float((float)v); break;
    case K_U32: *(uint32_t *)f = (uint32_t)llround(v * k->scale); break;
    case K_INT: *(int *)f = (int)llround(v); break;
    case K_LAW: *(nsm_law *)f = (nsm_law)llround(v); break;
    case K_PRESET:
    case K_EST_SCALE:
    default: break;
    }
}

/* Every keyed field of cfg into p->v (keys without a field keep their value). */
static void from_config(nsm_params *p, const nsm_app_config *cfg, int gains_only)
{
    for (int i = 0; i < NSM_PARAMS_COUNT; i++) {
        const key *k = &keys[i];
        if (k->k == K_PRESET || k->k == K_EST_SCALE) continue;
        if (gains_only && !k->gain) continue;
        p->v[i] = read_field(cfg, k);
    }
}

void nsm_params_init(nsm_params *p)
{
    nsm_app_config cfg;
    if (p == NULL) return;
    memset(p, 0, sizeof *p);
    nsm_app_default_config(&cfg);
    from_config(p, &cfg, 0);
    p->v[find("preset")] = (double)NSM_PRESET_TUNED;
    p->v[find("est_scale")] = 1.0;
}

static int check_value(nsm_params *p, const key *k, double v)
{
    if (!isfinite(v)) {
        set_err(p, "%s: value must be a finite number", k->name);
        return NSM_PARAMS_ERR_VALUE;
    }
    if ((k->lo_open ? !(v > k->lo) : !(v >= k->lo)) || !(v <= k->hi)) {
        set_err(p, "%s = %.10g: out of range %s%.10g, %.10g] %s", k->name, v, k->lo_open ? "(" : "[", k->lo, k->hi,
                k->unit);
        return NSM_PARAMS_ERR_VALUE;
    }
    if (k->integer && v != floor(v)) {
        set_err(p, "%s = %.10g: must be an integer", k->name, v);
        return NSM_PARAMS_ERR_VALUE;
    }
    if (k->k == K_REAL && v != 0.0 && nsm_from_float((float)v) == 0) {
        set_err(p, "%s = %.10g: below the resolution of nsm_real (" NSM_VARIANT_NAME ")", k->name, v);
        return NSM_PARAMS_ERR_VALUE;
    }
    if (k->k == K_U32 && v != 0.0 && llround(v * k->scale) == 0) {
        set_err(p, "%s = %.10g: below the resolution (1/%.0f %s)", k->name, v, k->scale, k->unit);
        return NSM_PARAMS_ERR_VALUE;
    }
    return NSM_PARAMS_OK;
}

int nsm_params_set(nsm_params *p, const char *key_name, double value)
{
    int i;
    int rc;
    if (p == NULL) return NSM_PARAMS_ERR_KEY;
    i = find(key_name);
    if (i < 0) {
        set_err(p, "unknown key '%s' (see --help-params / docs/ports.md)", key_name != NULL ? key_name : "(null)");
        return NSM_PARAMS_ERR_KEY;
    }
    rc = check_value(p, &keys[i], value);
    if (rc != NSM_PARAMS_OK) return rc;
    if (keys[i].k == K_PRESET) {
        nsm_app_config cfg;
        nsm_app_default_config(&cfg);
        (void)nsm_ctrl_preset((nsm_preset)(int)value, &cfg.ctrl);
        from_config(p, &cfg, 1);
    } else if (keys[i].k == K_EST_SCALE) {
        nsm_app_config cfg;
        nsm_app_default_config(&cfg);
        p->v[find("l1_est")] = value * nice_real(cfg.ctrl.geom_nominal.l1_m);
        p->v[find("l2_est")] = value * nice_real(cfg.ctrl.geom_nominal.l2_m);
    }
    p->v[i] = value;
    p->err[0] = '\0';
    return NSM_PARAMS_OK;
}

static int name_value(const char *key_name, const char *text, double *v)
{
    if (strcmp(key_name, "preset") == 0) {
        for (int i = 0; i < (int)NSM_PRESET_COUNT; i++) {
            if (strcmp(text, nsm_ctrl_preset_name((nsm_preset)i)) == 0) {
                *v = (double)i;
                return 1;
            }
        }
    } else if (strcmp(key_name, "law") == 0) {
        for (int i = 0; i < (int)(sizeof law_names / sizeof law_names[0]); i++) {
            if (strcmp(text, law_names[i]) == 0) {
                *v = (double)i;
                return 1;
            }
        }
        if (strcmp(text, "jt-pd") == 0) {
            *v = (double)NSM_LAW_JT_PD;
            return 1;
        }
    }
    return 0;
}

int nsm_params_set_text(nsm_params *p, const char *key_name, const char *value)
{
    char *end = NULL;
    double v;
    if (p == NULL) return NSM_PARAMS_ERR_KEY;
    if (find(key_name) < 0) return nsm_params_set(p, key_name, 0.0);
    if (value == NULL) value = "";
    if (name_value(key_name, value, &v)) return nsm_params_set(p, key_name, v);
    errno = 0;
    v = strtod(value, &end);
    if (end == value || *end != '\0' || errno == ERANGE) {
        set_err(p, "%s = '%s': not a number", key_name, value);
        return NSM_PARAMS_ERR_VALUE;
    }
    return nsm_params_set(p, key_name, v);
}

static char *trim(char *s)
{
    char *e;
    while (*s != '\0' && isspace((unsigned char)*s)) s++;
    e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1])) e--;
    *e = '\0';
    return s;
}

/* Parse "key = value" in line (modified in place). Empty after trimming: returns 1 (nothing to do). */
static int assign_line(nsm_params *p, char *line, int *rc)
{
    char *eq;
    char *k;
    char *v;
    char *hash = strchr(line, '#');
    if (hash != NULL) *hash = '\0';
    line = trim(line);
    if (*line == '\0') return 1;
    eq = strchr(line, '=');
    if (eq == NULL) {
        set_err(p, "expected 'key = value', got '%s'", line);
        *rc = NSM_PARAMS_ERR_SYNTAX;
        return 0;
    }
    *eq = '\0';
    k = trim(line);
    v = trim(eq + 1);
    if (*k == '\0' || *v == '\0' || strchr(v, '=') != NULL) {
        set_err(p, "expected 'key = value'");
        *rc = NSM_PARAMS_ERR_SYNTAX;
        return 0;
    }
    for (const char *c = k; *c != '\0'; c++) {
        if (!(isalnum((unsigned char)*c) || *c == '_')) {
            set_err(p, "bad key '%s' (letters, digits, '_')", k);
            *rc = NSM_PARAMS_ERR_SYNTAX;
            return 0;
        }
    }
    *rc = nsm_params_set_text(p, k, v);
    return 0;
}

int nsm_params_assign(nsm_params *p, const char *assignment)
{
    char buf[256];
    int rc = NSM_PARAMS_OK;
    if (p == NULL) return NSM_PARAMS_ERR_KEY;
    if (assignment == NULL || strlen(assignment) >= sizeof buf) {
        set_err(p, "assignment missing or too long (max %zu characters)", sizeof buf - 1u);
        return NSM_PARAMS_ERR_SYNTAX;
    }
    memcpy(buf, assignment, strlen(assignment) + 1u);
    if (assign_line(p, buf, &rc)) {
        set_err(p, "expected key=value, got '%s'", assignment);
        return NSM_PARAMS_ERR_SYNTAX;
    }
    return rc;
}

int nsm_params_get(const nsm_params *p, const char *key_name, double *value)
{
    int i = find(key_name);
    if (p == NULL || i < 0) return NSM_PARAMS_ERR_KEY;
    if (value != NULL) *value = p->v[i];
    return NSM_PARAMS_OK;
}

int nsm_params_index(const char *key_name) { return find(key_name); }

const char *nsm_params_name(int i) { return (i >= 0 && i < NSM_PARAMS_COUNT) ? keys[i].name : NULL; }

const char *nsm_params_unit(int i) { return (i >= 0 && i < NSM_PARAMS_COUNT) ? keys[i].unit : NULL; }

const char *nsm_params_help(int i) { return (i >= 0 && i < NSM_PARAMS_COUNT) ? keys[i].help : NULL; }

int nsm_params_range(int i, double *lo, double *hi, int *lo_open, int *integer)
{
    if (i < 0 || i >= NSM_PARAMS_COUNT) return NSM_PARAMS_ERR_KEY;
    if (lo != NULL) *lo = keys[i].lo;
    if (hi != NULL) *hi = keys[i].hi;
    if (lo_open != NULL) *lo_open = keys[i].lo_open;
    if (integer != NULL) *integer = keys[i].integer;
    return NSM_PARAMS_OK;
}

int nsm_params_describe(const nsm_params *p, int i, char *buf, size_t len)
{
    const key *k;
    if (p == NULL || i < 0 || i >= NSM_PARAMS_COUNT || buf == NULL) return -1;
    k = &keys[i];
    return snprintf(buf, len, "%-24s = %-10.6g # [%s] %s; %s%.6g, %.6g]%s", k->name, p->v[i], k->unit, k->help,
                    k->lo_open ? "(" : "[", k->lo, k->hi, k->integer ? ", integer" : "");
}

#define LINE_MAX_CHARS 511

/* One line of a file or text; on error the message gets the "origin:line: " prefix. */
static int load_line(nsm_params *p, char *line, const char *origin, int lineno)
{
    int rc = NSM_PARAMS_OK;
    if (!assign_line(p, line, &rc) && rc != NSM_PARAMS_OK) {
        char msg[NSM_PARAMS_ERR_LEN];
        (void)snprintf(msg, sizeof msg, "%s", p->err);
        set_err(p, "%s:%d: %s", origin, lineno, msg);
    }
    return rc;
}

int nsm_params_load_text(nsm_params *p, const char *text, const char *origin)
{
    char line[LINE_MAX_CHARS + 1];
    int lineno = 0;
    if (p == NULL) return NSM_PARAMS_ERR_KEY;
    if (origin == NULL) origin = "<text>";
    if (text == NULL) text = "";
    while (*text != '\0') {
        const char *nl = strchr(text, '\n');
        size_t n = nl != NULL ? (size_t)(nl - text) : strlen(text);
        int rc;
        lineno++;
        if (n > LINE_MAX_CHARS) {
            set_err(p, "%s:%d: line too long (max %d characters)", origin, lineno, LINE_MAX_CHARS);
            return NSM_PARAMS_ERR_SYNTAX;
        }
        memcpy(line, text, n);
        line[n] = '\0';
        text += n + (nl != NULL ? 1u : 0u);
        rc = load_line(p, line, origin, lineno);
        if (rc != NSM_PARAMS_OK) return rc;
    }
    p->err[0] = '\0';
    return NSM_PARAMS_OK;
}

int nsm_params_load_file(nsm_params *p, const char *path)
{
    char line[LINE_MAX_CHARS + 2]; /* + '\n' */
    int lineno = 0;
    FILE *fp;
    if (p == NULL) return NSM_PARAMS_ERR_KEY;
    fp = path != NULL ? fopen(path, "r") : NULL;
    if (fp == NULL) {
        set_err(p, "%s: cannot open: %s", path != NULL ? path : "(null)", strerror(errno));
        return NSM_PARAMS_ERR_IO;
    }
    while (fgets(line, (int)sizeof line, fp) != NULL) {
        size_t n = strlen(line);
        int rc;
        lineno++;
        if (n > 0u && line[n - 1u] == '\n') {
            line[--n] = '\0';
        } else if (n > LINE_MAX_CHARS) {
            set_err(p, "%s:%d: line too long (max %d characters)", path, lineno, LINE_MAX_CHARS);
            (void)fclose(fp);
            return NSM_PARAMS_ERR_SYNTAX;
        }
        rc = load_line(p, line, path, lineno);
        if (rc != NSM_PARAMS_OK) {
            (void)fclose(fp);
            return rc;
        }
    }
    if (ferror(fp)) {
        set_err(p, "%s: read error after line %d", path, lineno);
        (void)fclose(fp);
        return NSM_PARAMS_ERR_IO;
    }
    (void)fclose(fp);
    p->err[0] = '\0';
    return NSM_PARAMS_OK;
}

int nsm_params_apply(nsm_params *p, nsm_app_config *cfg)
{
    if (p == NULL || cfg == NULL) return NSM_PARAMS_ERR_CONFIG;
    nsm_app_default_config(cfg);
    for (int i = 0; i < NSM_PARAMS_COUNT; i++) write_field(cfg, &keys[i], p->v[i]);
    for (int j = 0; j < 2; j++) {
        if (!(cfg->q_min_rad[j] < cfg->q_max_rad[j])) {
            set_err(p, "q%d_min (%g) must be below q%d_max (%g)", j + 1, p->v[find(j == 0 ? "q1_min" : "q2_min")],
                    j + 1, p->v[find(j == 0 ? "q1_max" : "q2_max")]);
            return NSM_PARAMS_ERR_CONFIG;
        }
    }
    if (!(cfg->r_min_m < cfg->r_max_m)) {
        set_err(p, "r_min (%g) must be below r_max (%g)", p->v[find("r_min")], p->v[find("r_max")]);
        return NSM_PARAMS_ERR_CONFIG;
    }
    if (cfg->feedback_hold_ticks >= cfg->feedback_timeout_ticks) {
        set_err(p, "feedback_hold_ticks (%u) must be below feedback_timeout_ticks (%u)",
                (unsigned)cfg->feedback_hold_ticks, (unsigned)cfg->feedback_timeout_ticks);
        return NSM_PARAMS_ERR_CONFIG;
    }
    if (nsm_ctrl_config_check(&cfg->ctrl) != NSM_OK) {
        set_err(p, "controller configuration rejected by nsm_ctrl_config_check");
        return NSM_PARAMS_ERR_CONFIG;
    }
    p->err[0] = '\0';
    return NSM_PARAMS_OK;
}

const char *nsm_params_error(const nsm_params *p) { return p != NULL ? p->err : "no parameter set"; }
