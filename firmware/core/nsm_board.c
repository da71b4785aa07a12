/* The board protocol handler and codec (see nsm_board.h and docs/protocol.md, "Board protocol"). */
#include "nsm_board.h"

#include <stddef.h>
#include <string.h>

#include "nsm_app.h"
#include "nsm_param_table.h"
#include "nsm_proto.h"

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static void frame_start(nsm_can_frame *f, uint32_t id)
{
    f->id = id;
    f->dlc = 8u;
    memset(f->data, 0, sizeof f->data);
}

int nsm_board_decode_request(const nsm_can_frame *f, nsm_board_request *r)
{
    if (f == NULL || r == NULL) return NSM_ERR_ARG;
    if (f->id != NSM_PROTO_BOARD_REQUEST_ID || f->dlc != NSM_PROTO_DLC_BOARD_REQUEST) return NSM_ERR_FRAME;
    r->op = f->data[0];
    r->seq = f->data[1];
    r->param_id = (uint16_t)((unsigned)f->data[2] | ((unsigned)f->data[3] << 8));
    r->value_bits = get_u32(&f->data[4]);
    return NSM_OK;
}

int nsm_board_encode_request(const nsm_board_request *r, nsm_can_frame *f)
{
    if (f == NULL || r == NULL) return NSM_ERR_ARG;
    frame_start(f, NSM_PROTO_BOARD_REQUEST_ID);
    f->data[0] = r->op;
    f->data[1] = r->seq;
    f->data[2] = (uint8_t)r->param_id;
    f->data[3] = (uint8_t)(r->param_id >> 8);
    put_u32(&f->data[4], r->value_bits);
    return NSM_OK;
}

int nsm_board_encode_reply(const nsm_board_reply *r, nsm_can_frame *f)
{
    if (f == NULL || r == NULL) return NSM_ERR_ARG;
    frame_start(f, NSM_PROTO_BOARD_REPLY_ID);
    f->data[0] = r->op;
    f->data[1] = r->seq;
    f->data[2] = r->result;
    f->data[3] = r->changes;
    put_u32(&f->data[4], r->value_bits);
    return NSM_OK;
}

int nsm_board_decode_reply(const nsm_can_frame *f, nsm_board_reply *r)
{
    if (f == NULL || r == NULL) return NSM_ERR_ARG;
    if (f->id != NSM_PROTO_BOARD_REPLY_ID || f->dlc != NSM_PROTO_DLC_BOARD_REPLY) return NSM_ERR_FRAME;
    r->op = f->data[0];
    r->seq = f->data[1];
    r->result = f->data[2];
    r->changes = f->data[3];
    r->value_bits = get_u32(&f->data[4]);
    return NSM_OK;
}

int nsm_board_encode_version(const nsm_board_version *v, nsm_can_frame *f)
{
    if (f == NULL || v == NULL) return NSM_ERR_ARG;
    frame_start(f, NSM_PROTO_BOARD_VERSION_ID);
    f->data[0] = v->protocol_version;
    f->data[1] = v->fw_major;
    f->data[2] = v->fw_minor;
    f->data[3] = v->variant;
    put_u32(&f->data[4], v->build_id);
    return NSM_OK;
}

int nsm_board_decode_version(const nsm_can_frame *f, nsm_board_version *v)
{
    if (f == NULL || v == NULL) return NSM_ERR_ARG;
    if (f->id != NSM_PROTO_BOARD_VERSION_ID || f->dlc != NSM_PROTO_DLC_BOARD_VERSION) return NSM_ERR_FRAME;
    v->protocol_version = f->data[0];
    v->fw_major = f->data[1];
    v->fw_minor = f->data[2];
    v->variant = f->data[3];
    v->build_id = get_u32(&f->data[4]);
    return NSM_OK;
}

/* ---- handler ---- */

static void queue(nsm_board *b, const nsm_can_frame *f)
{
    if (b->txq_n < NSM_BOARD_TXQ) b->txq[b->txq_n++] = *f;
}

/* The arm is at rest under no control: writes may change the loop. */
static int at_rest(const nsm_app *app)
{
    nsm_app_state s = nsm_app_get_state(app);
    return s == NSM_APP_BOOT || s == NSM_APP_FAULT || (s == NSM_APP_WAIT_DRIVES && !app->run);
}

/* Not a Board_Reply result: the request's user path is checked over the next ticks (its reply then). */
#define BOARD_PENDING 0xFFu

static uint8_t path_result(nsm_path_reason why)
{
    return why != NSM_PATH_OK && why <= NSM_PATH_ENVELOPE ? (uint8_t)(NSM_BOARD_NO_STORE + (int)why)
                                                          : (uint8_t)NSM_BOARD_OUT_OF_RANGE;
}

/* Apply cfg (a modified copy of the app's) if the state and the configuration check allow it; a user path is checked
 * NSM_BOARD_SCAN_POINTS points per tick first (BOARD_PENDING; nothing changes until it passes). */
static uint8_t apply(nsm_app *app, const nsm_app_config *cfg)
{
    nsm_board *b = &app->board;
    nsm_path_reason why;
    if (!at_rest(app)) return NSM_BOARD_REFUSED_STATE;
    if (nsm_app_config_check_unscanned(cfg, &b->pend_tr, &b->pend_lim, &why) != NSM_OK) return path_result(why);
    if (cfg->user_path.type == NSM_PATH_DEFAULT) {
        if (nsm_app_reconfigure_scanned(app, cfg, NULL) != NSM_OK) return NSM_BOARD_OUT_OF_RANGE;
        b->changes++;
        return NSM_BOARD_ACCEPTED;
    }
    nsm_path_scan_begin(&b->pend_scan, &b->pend_tr, &b->pend_lim);
    if (b->pend_scan.done) return path_result(b->pend_scan.reason); /* the workspace, at once */
    b->pend_cfg = *cfg;
    b->pending = 1;
    return BOARD_PENDING;
}

/* The scan has passed or failed: apply the pending configuration if it passed and the arm is still at rest. */
static uint8_t apply_scanned(nsm_app *app)
{
    nsm_board *b = &app->board;
    if (b->pend_scan.reason != NSM_PATH_OK) return path_result(b->pend_scan.reason);
    if (!at_rest(app)) return NSM_BOARD_REFUSED_STATE;
    if (nsm_app_reconfigure_scanned(app, &b->pend_cfg, &b->pend_tr) != NSM_OK) return NSM_BOARD_OUT_OF_RANGE;
    b->changes++;
    return NSM_BOARD_ACCEPTED;
}

/* Both drives report IDLE (or were never heard) and no enable is pending: the arm is not under control. */
static int drives_idle(const nsm_app *app)
{
    uint32_t i;
    for (i = 0; i < 2u; i++) {
        const nsm_link_drive *d = &app->link.drive[i];
        if (d->hb_seen && d->hb.axis_state != NSM_AXIS_STATE_IDLE) return 0;
    }
    return (app->tx.pending & NSM_TX_ENABLE) == 0u;
}

/* v (< 2^24 after the clamp) as IEEE-754 single bits, exact. */
static uint32_t u24_to_f32(uint32_t v)
{
    uint32_t e = 23u;
    if (v == 0u) return 0u;
    if (v > 0xFFFFFFu) v = 0xFFFFFFu;
    while (e > 0u && (v >> e) == 0u) e--;
    return ((127u + e) << 23) | ((v << (23u - e)) & 0x7FFFFFu);
}

static uint8_t save(nsm_app *app, uint32_t *value)
{
    nsm_cfgstore_info info;
    int rc;
    if (!at_rest(app) || !drives_idle(app)) return NSM_BOARD_REFUSED_STATE;
    rc = nsm_cfgstore_save(&app->cfg, &info);
    if (rc == NSM_ERR_CONFIG) return NSM_BOARD_NO_STORE;
    if (rc != NSM_OK) return NSM_BOARD_STORE_FAILED;
    app->board.store = info;
    app->cfg_lost = 0u;
    *value = u24_to_f32(info.seq);
    return NSM_BOARD_ACCEPTED;
}

static uint8_t load_done(nsm_app *app, const nsm_cfgstore_info *info, uint32_t *value)
{
    app->board.store = *info;
    app->cfg_lost = 0u;
    *value = u24_to_f32(info->seq);
    return NSM_BOARD_ACCEPTED;
}

static uint8_t load(nsm_app *app, uint32_t *value)
{
    nsm_app_config cfg = app->cfg;
    nsm_cfgstore_info info;
    uint8_t r;
    if (!at_rest(app)) return NSM_BOARD_REFUSED_STATE;
    (void)nsm_cfgstore_load(&cfg, &info);
    if (info.status == (uint8_t)NSM_CFG_NO_STORE) return NSM_BOARD_NO_STORE;
    if (info.status != (uint8_t)NSM_CFG_LOADED) return NSM_BOARD_NO_RECORD;
    r = apply(app, &cfg);
    if (r == BOARD_PENDING) app->board.pend_info = info;
    if (r != NSM_BOARD_ACCEPTED) return r;
    return load_done(app, &info, value);
}

int nsm_board_boot(struct nsm_app_s *app, nsm_app_config *cfg)
{
    nsm_cfgstore_info info;
    int rc;
    if (app == NULL || cfg == NULL) return NSM_ERR_ARG;
    (void)nsm_cfgstore_load(cfg, &info);
    rc = nsm_app_init(app, cfg);
    app->board.store = info;
    if (info.status == (uint8_t)NSM_CFG_LOST) app->cfg_lost = 1u;
    return rc;
}

static uint8_t set_param(nsm_app *app, const nsm_board_request *rq, uint32_t *value)
{
    nsm_app_config cfg = app->cfg;
    int rc;
    if (nsm_param_def_at((int)rq->param_id) == NULL) return NSM_BOARD_UNKNOWN_ID;
    if (!at_rest(app)) return NSM_BOARD_REFUSED_STATE;
    rc = nsm_param_write_f32(&cfg, (int)rq->param_id, rq->value_bits);
    if (rc != NSM_PARAM_OK) return NSM_BOARD_OUT_OF_RANGE;
    rc = apply(app, &cfg);
    if (rc == NSM_BOARD_ACCEPTED) (void)nsm_param_read_f32(&app->cfg, (int)rq->param_id, value);
    return (uint8_t)rc;
}

/* START: optional law (low byte) and preset (high byte) of Param_Id, 0xFF = keep. */
static uint8_t start(nsm_app *app, const nsm_board_request *rq)
{
    uint32_t law = rq->param_id & 0xFFu, preset = (uint32_t)rq->param_id >> 8;
    nsm_app_state s = nsm_app_get_state(app);
    if (s == NSM_APP_FAULT || app->run || app->cnt.rx_node_collision != 0u) return NSM_BOARD_REFUSED_STATE;
    if (law != 0xFFu || preset != 0xFFu) {
        nsm_app_config cfg = app->cfg;
        uint8_t r;
        if (law != 0xFFu) {
            if (law > (uint32_t)NSM_LAW_JT_PD) return NSM_BOARD_OUT_OF_RANGE;
            cfg.ctrl.law = (nsm_law)law;
        }
        if (preset != 0xFFu) {
            nsm_law keep = cfg.ctrl.law;
            nsm_geom est = cfg.ctrl.geom_est;
            if (preset >= (uint32_t)NSM_PRESET_COUNT || nsm_ctrl_preset((nsm_preset)preset, &cfg.ctrl) != NSM_OK)
                return NSM_BOARD_OUT_OF_RANGE;
            cfg.ctrl.law = keep;
            cfg.ctrl.geom_est = est;
        }
        r = apply(app, &cfg);
        if (r != NSM_BOARD_ACCEPTED) return r;
    }
    return nsm_app_start(app) == NSM_OK ? (uint8_t)NSM_BOARD_ACCEPTED : (uint8_t)NSM_BOARD_REFUSED_STATE;
}

static void reply(nsm_board *b, const nsm_board_request *rq, uint8_t res, uint32_t value)
{
    nsm_board_reply rp;
    nsm_can_frame out;
    rp.op = rq->op;
    rp.seq = rq->seq;
    rp.result = res;
    rp.changes = (uint8_t)b->changes;
    rp.value_bits = value;
    (void)nsm_board_encode_reply(&rp, &out);
    queue(b, &out);
}

/* One more step of a pending request's path check; at its end, apply and answer it (with room for the reply). */
static void pending_step(nsm_app *app)
{
    nsm_board *b = &app->board;
    uint32_t value = 0u;
    uint8_t res;
    if (!b->pending || b->txq_n + 1u > NSM_BOARD_TXQ) return;
    if (!nsm_path_scan_step(&b->pend_scan, &b->pend_tr, &b->pend_lim, NSM_BOARD_SCAN_POINTS)) return;
    b->pending = 0;
    res = apply_scanned(app);
    if (res == NSM_BOARD_ACCEPTED) {
        if (b->pend_rq.op == NSM_BOARD_OP_SET_PARAM) {
            (void)nsm_param_read_f32(&app->cfg, (int)b->pend_rq.param_id, &value);
        } else if (b->pend_rq.op == NSM_BOARD_OP_LOAD) {
            res = load_done(app, &b->pend_info, &value);
        } else if (b->pend_rq.op == NSM_BOARD_OP_START) {
            res = nsm_app_start(app) == NSM_OK ? (uint8_t)NSM_BOARD_ACCEPTED : (uint8_t)NSM_BOARD_REFUSED_STATE;
        }
    }
    reply(b, &b->pend_rq, res, value);
}

/* While a path check is pending only what leaves the configuration alone is served. */
static int served_while_pending(uint8_t op)
{
    return op == NSM_BOARD_OP_GET_PARAM || op == NSM_BOARD_OP_VERSION || op == NSM_BOARD_OP_STOP ||
           op == NSM_BOARD_OP_ESTOP || op == NSM_BOARD_OP_CLEAR_FAULTS;
}

static void handle_one(nsm_app *app, const nsm_can_frame *f)
{
    nsm_board *b = &app->board;
    nsm_board_request rq;
    nsm_can_frame out;
    uint8_t res = NSM_BOARD_ACCEPTED;
    uint32_t value = 0u;
    if (nsm_board_decode_request(f, &rq) != NSM_OK) return;
    if (b->txq_n + 2u > NSM_BOARD_TXQ) { /* room for a reply and a version frame */
        app->cnt.rx_board_dropped++;
        return;
    }
    if (b->pending && !served_while_pending(rq.op)) {
        reply(b, &rq, NSM_BOARD_REFUSED_STATE, 0u);
        return;
    }
    switch (rq.op) {
    case NSM_BOARD_OP_GET_PARAM:
        if (nsm_param_read_f32(&app->cfg, (int)rq.param_id, &value) != NSM_PARAM_OK) res = NSM_BOARD_UNKNOWN_ID;
        break;
    case NSM_BOARD_OP_SET_PARAM: res = set_param(app, &rq, &value); break;
    case NSM_BOARD_OP_DEFAULTS: {
        nsm_app_config cfg;
        nsm_app_default_config(&cfg);
        cfg.autostart = app->cfg.autostart; /* the port's choice, not a setting of the arm */
        res = apply(app, &cfg);
        break;
    }
    case NSM_BOARD_OP_SAVE: res = save(app, &value); break;
    case NSM_BOARD_OP_LOAD: res = load(app, &value); break;
    case NSM_BOARD_OP_CLEAR_FAULTS: nsm_app_clear_faults(app); break;
    case NSM_BOARD_OP_START: res = start(app, &rq); break;
    case NSM_BOARD_OP_STOP: (void)nsm_app_stop(app); break;
    case NSM_BOARD_OP_ESTOP: nsm_app_request_estop(app); break;
    case NSM_BOARD_OP_VERSION: break;
    default: res = NSM_BOARD_UNKNOWN_OP; break;
    }
    if (res == BOARD_PENDING) {
        b->pend_rq = rq; /* answered when its path check ends (pending_step) */
        return;
    }
    reply(b, &rq, res, value);
    if (rq.op == NSM_BOARD_OP_VERSION) {
        nsm_board_version v;
        v.protocol_version = (uint8_t)NSM_BOARD_PROTOCOL_VERSION;
        v.fw_major = (uint8_t)NSM_FW_VERSION_MAJOR;
        v.fw_minor = (uint8_t)NSM_FW_VERSION_MINOR;
#if defined(NSM_FIXED) && NSM_FIXED
        v.variant = 1u;
#else
        v.variant = 0u;
#endif
        v.build_id = (uint32_t)NSM_BUILD_ID;
        (void)nsm_board_encode_version(&v, &out);
        queue(b, &out);
    }
}

void nsm_board_handle(struct nsm_app_s *app)
{
    nsm_board *b;
    uint32_t i, sent = 0u;
    if (app == NULL) return;
    b = &app->board;
    pending_step(app);
    for (i = 0; i < app->link.board_req_n && i < NSM_LINK_BOARD_REQ_MAX; i++) handle_one(app, &app->link.board_req[i]);
    app->link.board_req_n = 0u;
    while (sent < b->txq_n && nsm_tx_send(&app->tx, &app->cnt, &b->txq[sent]) == NSM_OK) sent++;
    if (sent > 0u) {
        for (i = sent; i < b->txq_n; i++) b->txq[i - sent] = b->txq[i];
        b->txq_n -= sent;
    }
}
