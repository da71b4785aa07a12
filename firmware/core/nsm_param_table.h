/**
 * @file nsm_param_table.h
 * The one parameter table of every port (board, Linux, SIL): for each named parameter its unit,
 * one-line help, kind, the field of nsm_app_config it sets and its accepted range. The index in
 * the table is the parameter id of the board protocol (Board_Request.Param_Id in the DBC).
 *
 * Portable: no stdio, no heap. The bounds are float data; the board-side functions here
 * (nsm_param_check_f32, nsm_param_write_f32, nsm_param_read_f32) only compare and convert their
 * IEEE-754 bits with integer arithmetic, so the fixed-point image links no floating point.
 * The host ports' text layer (firmware/ports/common/nsm_params.c: names, files, doubles) is built on
 * this table.
 */
#ifndef NSM_PARAM_TABLE_H
#define NSM_PARAM_TABLE_H

#include <stddef.h>
#include <stdint.h>

#include "nsm_app_config.h"

/** Kind of a parameter: how its value maps onto nsm_app_config. */
typedef enum {
    NSM_PARAM_REAL,     /**< nsm_real field */
    NSM_PARAM_U32,      /**< uint32_t field = value * scale, rounded (e.g. s -> us) */
    NSM_PARAM_INT,      /**< int field (0/1 switches) */
    NSM_PARAM_LAW,      /**< nsm_law field */
    NSM_PARAM_PRESET,   /**< no field: reloads every gain and limit from nsm_ctrl_preset */
    NSM_PARAM_EST_SCALE /**< no field: l1_est, l2_est = value * the nominal lengths */
} nsm_param_kind;

/** One parameter. */
typedef struct {
    const char *name; /**< key, e.g. "kd1" */
    const char *unit; /**< "N*m*s/rad", "s", "ticks", "1" (dimensionless), ... */
    const char *help; /**< one line */
    nsm_param_kind kind;
    size_t off;       /**< offset of the field in nsm_app_config (REAL, U32, INT, LAW) */
    double scale;     /**< U32: field = value * scale (1 or 1e6); 1 otherwise */
    double lo, hi;    /**< accepted range [lo, hi] (lo excluded if lo_open) */
    int lo_open;      /**< 1: lo itself is rejected */
    int integer;      /**< 1: the value must be an integer */
    int gain;         /**< 1: reloaded by the preset key */
    uint32_t scale_u; /**< scale as an integer (the board side never touches the doubles' values) */
} nsm_param_def;

/** Number of parameters (ids 0 .. NSM_PARAM_COUNT - 1). */
#define NSM_PARAM_COUNT 97

/** Result of a board-side check or write (the board protocol's result codes map onto these). */
typedef enum {
    NSM_PARAM_OK = 0,
    NSM_PARAM_ERR_ID = -1,    /**< no such parameter */
    NSM_PARAM_ERR_RANGE = -2, /**< NaN/Inf, out of range, not an integer, or below the resolution */
} nsm_param_err;

/** Parameter i, or NULL if i is out of range. */
const nsm_param_def *nsm_param_def_at(int i);
/** Id of the parameter called name, or -1. */
int nsm_param_find(const char *name);

/** Check an IEEE-754 single value (its bits b) against parameter i's range and integer rule (integer-only). */
int nsm_param_check_f32(int i, uint32_t b);
/** Write value (IEEE-754 single bits) into cfg after nsm_param_check_f32; the preset and est_scale keys
 *  act as in nsm_params.h (reload the gains; set the estimated lengths). NSM_PARAM_OK or an error. */
int nsm_param_write_f32(nsm_app_config *cfg, int i, uint32_t b);
/** Value of parameter i in cfg as IEEE-754 single bits (preset and est_scale: 0, they have no field);
 *  NSM_PARAM_ERR_ID for a bad i. */
int nsm_param_read_f32(const nsm_app_config *cfg, int i, uint32_t *value_bits);

/** Parameter i of cfg as the configuration record's word (nsm_cfgstore.h): REAL as IEEE-754 single bits in the
 *  table's unit (portable between the float and fixed builds), U32 / INT / LAW / PRESET as the field's integer
 *  (exact), EST_SCALE 0 (no field). NSM_PARAM_ERR_ID for a bad i. */
int nsm_param_get_word(const nsm_app_config *cfg, int i, uint32_t *word);
/** Set parameter i of cfg from a record word (the inverse of nsm_param_get_word; EST_SCALE is ignored, PRESET
 *  sets the field only, reloading nothing), checked against the table's range. NSM_PARAM_OK or an error
 *  (cfg then may hold the rejected value: decode into a copy). */
int nsm_param_set_word(nsm_app_config *cfg, int i, uint32_t word);

#endif /* NSM_PARAM_TABLE_H */
