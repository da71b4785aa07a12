/**
 * @file nsm_params.h
 * Flat, named parameter set of the host ports (SIL library, Linux executable):
 * the text layer (names, files, doubles) over the one parameter table of every
 * port, firmware/core/nsm_param_table.h (keys, units, ranges, the fields of
 * nsm_app_config; the board takes the same table over CAN by id), so that every
 * port accepts exactly the same keys (`make ports-host`; list: docs/ports.md or
 * `nsm_linux --help-params`). Host only: uses double and stdio.
 *
 * Values are kept as doubles (get returns exactly what was set); the
 * conversion to nsm_real (nsm_from_float) happens in nsm_params_apply.
 * Keys with side effects, applied at the moment they are set:
 *  - preset: reloads every controller gain and limit from nsm_ctrl_preset
 *    (kd*, alpha*, ki*, kappa, gamma, lambda, sigma_smooth, tau_max*,
 *    sin_q2_min, w_max, sigma_max, gamma_theta, theta_max, kp_jt*, kv_jt*);
 *    law and the estimated link lengths are kept. Set it before single gains.
 *  - est_scale: sets l1_est = scale * l1 and l2_est = scale * l2 (nominal,
 *    Table 1 lengths), e.g. 0.1 or 1.9 for 90% uncertainty.
 */
#ifndef NSM_PARAMS_H
#define NSM_PARAMS_H

#include <stddef.h>

#include "nsm_app.h"

/** Return codes (0 ok, negative errors; the message is in nsm_params_error()). */
typedef enum {
    NSM_PARAMS_OK = 0,
    NSM_PARAMS_ERR_KEY = -1,    /**< unknown key */
    NSM_PARAMS_ERR_VALUE = -2,  /**< value not finite, out of range, not an integer, or 0 in Q15.16 */
    NSM_PARAMS_ERR_SYNTAX = -3, /**< a line is not `key = value` (message has the line number) */
    NSM_PARAMS_ERR_IO = -4,     /**< file cannot be opened or read */
    NSM_PARAMS_ERR_CONFIG = -5  /**< the combination is rejected (e.g. q1_min >= q1_max) */
} nsm_params_err;

/** Number of keys (nsm_params_name(0 .. NSM_PARAMS_COUNT - 1)). */
#define NSM_PARAMS_COUNT 97
/** Longest error message, including the terminating NUL. */
#define NSM_PARAMS_ERR_LEN 256

/** A parameter set (caller-allocated). */
typedef struct {
    double v[NSM_PARAMS_COUNT];   /**< values, in the order of the key table */
    char err[NSM_PARAMS_ERR_LEN]; /**< last error message ("" after success) */
} nsm_params;

/** Fill p with the defaults (nsm_app_default_config: preset tuned, law nsmc, ...). */
void nsm_params_init(nsm_params *p);
/** Set key to value. NSM_PARAMS_OK, NSM_PARAMS_ERR_KEY or NSM_PARAMS_ERR_VALUE (p unchanged). */
int nsm_params_set(nsm_params *p, const char *key, double value);
/** Set key from text: a number, or for preset/law a name ("tuned", "pd", ...). Errors as nsm_params_set
 *  (NSM_PARAMS_ERR_VALUE for text that is no number). */
int nsm_params_set_text(nsm_params *p, const char *key, const char *value);
/** Parse one `key = value` (or `key=value`) assignment, e.g. from --param. Also NSM_PARAMS_ERR_SYNTAX. */
int nsm_params_assign(nsm_params *p, const char *assignment);
/** Value of key into *value. NSM_PARAMS_OK or NSM_PARAMS_ERR_KEY (*value untouched). */
int nsm_params_get(const nsm_params *p, const char *key, double *value);
/** Index of key in the table, or -1. */
int nsm_params_index(const char *key);
/** Name of key i, or NULL if i is out of range. */
const char *nsm_params_name(int i);
/** Unit of key i ("m", "s", "ticks", "1" for dimensionless, ...), or NULL. */
const char *nsm_params_unit(int i);
/** One-line description of key i, or NULL. */
const char *nsm_params_help(int i);
/** Accepted range of key i: [*lo, *hi], lo excluded if *lo_open; *integer = 1 for integer keys.
 *  NSM_PARAMS_OK or NSM_PARAMS_ERR_KEY. Any pointer may be NULL. */
int nsm_params_range(int i, double *lo, double *hi, int *lo_open, int *integer);
/** Write one line "key = value  # [unit] help (range)" for key i into buf (returns snprintf's count, -1 for a bad i). */
int nsm_params_describe(const nsm_params *p, int i, char *buf, size_t len);
/** Load `key = value` lines from text (origin names it in messages). Blank lines and `#` comments
 *  are skipped. Stops at the first bad line: NSM_PARAMS_ERR_SYNTAX / _KEY / _VALUE, message
 *  "origin:LINE: ...". Lines before it stay applied. */
int nsm_params_load_text(nsm_params *p, const char *text, const char *origin);
/** nsm_params_load_text on the contents of a file (NSM_PARAMS_ERR_IO if it cannot be read). */
int nsm_params_load_file(nsm_params *p, const char *path);
/** Build cfg: nsm_app_default_config, then every key converted with nsm_from_float (integers exactly).
 *  Checks the combination (limits ordered, feedback_hold < feedback_timeout, nsm_ctrl_config_check):
 *  NSM_PARAMS_OK or NSM_PARAMS_ERR_CONFIG (cfg is filled in either case). */
int nsm_params_apply(nsm_params *p, nsm_app_config *cfg);
/** Last error message of p ("" if the last call succeeded). */
const char *nsm_params_error(const nsm_params *p);

#endif /* NSM_PARAMS_H */
