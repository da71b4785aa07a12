/* Lawicel SLCAN codec and adapter emulation (see slcan.h). */
#include "slcan.h"

#include <string.h>

static const char HEX[] = "0123456789ABCDEF";

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

/* n hex digits at s into *v; 0 ok, SLCAN_ERR_HEX otherwise. */
static int parse_hex(const char *s, size_t n, uint32_t *v)
{
    uint32_t x = 0u;
    for (size_t i = 0; i < n; i++) {
        int d = hexval(s[i]);
        if (d < 0) return SLCAN_ERR_HEX;
        x = (x << 4) | (uint32_t)d;
    }
    *v = x;
    return SLCAN_OK;
}

static void put_hex(char *out, uint32_t v, unsigned digits)
{
    for (unsigned i = 0; i < digits; i++) out[digits - 1u - i] = HEX[(v >> (4u * i)) & 0xFu];
}

int slcan_encode(const slcan_frame *f, long timestamp_ms, char *buf, size_t len)
{
    unsigned id_digits;
    size_t n;
    size_t k;
    if (f == NULL || buf == NULL) return SLCAN_ERR_BUF;
    if (f->dlc > 8u) return SLCAN_ERR_DLC;
    if (f->id > (f->extended ? 0x1FFFFFFFu : 0x7FFu)) return SLCAN_ERR_ID;
    id_digits = f->extended ? 8u : 3u;
    n = 1u + id_digits + 1u + (f->remote ? 0u : 2u * f->dlc) + (timestamp_ms >= 0 ? 4u : 0u) + 1u;
    if (len < n + 1u) return SLCAN_ERR_BUF;
    buf[0] = f->remote ? (f->extended ? 'R' : 'r') : (f->extended ? 'T' : 't');
    put_hex(buf + 1, f->id, id_digits);
    k = 1u + id_digits;
    buf[k++] = (char)('0' + f->dlc);
    if (!f->remote) {
        for (unsigned i = 0; i < f->dlc; i++) {
            put_hex(buf + k, f->data[i], 2u);
            k += 2u;
        }
    }
    if (timestamp_ms >= 0) {
        put_hex(buf + k, (uint32_t)(timestamp_ms % 60000L), 4u);
        k += 4u;
    }
    buf[k++] = '\r';
    buf[k] = '\0';
    return (int)k;
}

int slcan_decode(const char *line, size_t len, slcan_frame *f, long *timestamp_ms)
{
    slcan_frame out;
    unsigned id_digits;
    size_t data_at;
    size_t body;
    uint32_t v;
    int rc;
    if (line == NULL || f == NULL) return SLCAN_ERR_BUF;
    if (len == 0u) return SLCAN_ERR_TYPE;
    memset(&out, 0, sizeof out);
    switch (line[0]) {
    case 't': break;
    case 'T': out.extended = 1u; break;
    case 'r': out.remote = 1u; break;
    case 'R': out.extended = 1u; out.remote = 1u; break;
    default: return SLCAN_ERR_TYPE;
    }
    id_digits = out.extended ? 8u : 3u;
    data_at = 1u + id_digits + 1u;
    if (len < data_at) return SLCAN_ERR_LEN;
    rc = parse_hex(line + 1, id_digits, &v);
    if (rc != SLCAN_OK) return rc;
    if (v > (out.extended ? 0x1FFFFFFFu : 0x7FFu)) return SLCAN_ERR_ID;
    out.id = v;
    if (line[data_at - 1u] < '0' || line[data_at - 1u] > '9') return SLCAN_ERR_DLC;
    if (line[data_at - 1u] > '8') return SLCAN_ERR_DLC;
    out.dlc = (uint8_t)(line[data_at - 1u] - '0');
    body = out.remote ? 0u : 2u * out.dlc;
    if (len != data_at + body && len != data_at + body + 4u) return SLCAN_ERR_LEN;
    if (len == data_at + body + 4u && timestamp_ms == NULL) return SLCAN_ERR_LEN;
    for (unsigned i = 0; i < body / 2u; i++) {
        rc = parse_hex(line + data_at + 2u * i, 2u, &v);
        if (rc != SLCAN_OK) return rc;
        out.data[i] = (uint8_t)v;
    }
    if (len == data_at + body + 4u) {
        rc = parse_hex(line + data_at + body, 4u, &v);
        if (rc != SLCAN_OK) return rc;
        *timestamp_ms = (long)v;
    } else if (timestamp_ms != NULL) {
        *timestamp_ms = -1;
    }
    *f = out;
    return SLCAN_OK;
}

const char *slcan_strerror(int err)
{
    switch (err) {
    case SLCAN_OK: return "ok";
    case SLCAN_ERR_TYPE: return "not a frame line";
    case SLCAN_ERR_LEN: return "length does not match the DLC";
    case SLCAN_ERR_HEX: return "not a hex digit";
    case SLCAN_ERR_ID: return "identifier out of range";
    case SLCAN_ERR_DLC: return "DLC not 0..8";
    case SLCAN_ERR_BUF: return "buffer too small";
    default: return "?";
    }
}

/* ---- adapter side ---- */

void slcan_adapter_init(slcan_adapter *a)
{
    if (a == NULL) return;
    memset(a, 0, sizeof *a);
    a->bitrate_code = -1;
}

static void reply(const slcan_sink *s, const char *text) { s->reply(s->ctx, text, strlen(text)); }

static void ok(const slcan_sink *s) { reply(s, "\r"); }

static void bell(slcan_adapter *a, const slcan_sink *s)
{
    a->cnt.errors++;
    reply(s, "\a");
}

static int all_hex(const char *p, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (hexval(p[i]) < 0) return 0;
    }
    return 1;
}

/* A command that is only allowed while the channel is closed and takes a fixed-size argument. */
static void closed_only(slcan_adapter *a, const slcan_sink *s, int valid)
{
    if (a->open || !valid) bell(a, s);
    else ok(s);
}

static void command(slcan_adapter *a, const char *c, size_t n, const slcan_sink *s)
{
    a->cnt.commands++;
    if (n == 0u) {
        ok(s);
        return;
    }
    switch (c[0]) {
    case 't':
    case 'T':
    case 'r':
    case 'R': {
        slcan_frame f;
        if (!a->open || a->listen_only || slcan_decode(c, n, &f, NULL) != SLCAN_OK) {
            bell(a, s);
            return;
        }
        if (s->frame(s->ctx, &f) < 0) {
            bell(a, s);
            return;
        }
        a->cnt.frames++;
        reply(s, f.extended ? "Z\r" : "z\r");
        return;
    }
    case 'S':
        if (n == 2u && c[1] >= '0' && c[1] <= '9' && !a->open) {
            a->bitrate_code = c[1] - '0';
            ok(s);
        } else {
            bell(a, s);
        }
        return;
    case 's':
        closed_only(a, s, n == 5u && all_hex(c + 1, 4u));
        if (!a->open && n == 5u && all_hex(c + 1, 4u)) a->bitrate_code = 100;
        return;
    case 'O':
    case 'L':
        if (n != 1u || a->open) {
            bell(a, s);
            return;
        }
        a->open = 1;
        a->listen_only = c[0] == 'L';
        ok(s);
        return;
    case 'C':
        if (n != 1u || !a->open) {
            bell(a, s);
            return;
        }
        a->open = 0;
        a->listen_only = 0;
        ok(s);
        return;
    case 'V':
    case 'v':
        if (n != 1u) {
            bell(a, s);
            return;
        }
        reply(s, c[0] == 'V' ? "V0101\r" : "v0101\r");
        return;
    case 'N':
        if (n != 1u) {
            bell(a, s);
            return;
        }
        reply(s, "NNSM1\r");
        return;
    case 'F': {
        char r[5];
        uint8_t fl;
        if (n != 1u || !a->open) {
            bell(a, s);
            return;
        }
        /* Read the flags only to report them: the status callback may clear them (slcan_link does). */
        fl = s->status != NULL ? s->status(s->ctx) : 0u;
        r[0] = 'F';
        put_hex(r + 1, fl, 2u);
        r[3] = '\r';
        r[4] = '\0';
        reply(s, r);
        return;
    }
    case 'Z':
        closed_only(a, s, n == 2u && (c[1] == '0' || c[1] == '1'));
        if (!a->open && n == 2u && (c[1] == '0' || c[1] == '1')) a->timestamps = c[1] == '1';
        return;
    case 'M':
    case 'm':
        closed_only(a, s, n == 9u && all_hex(c + 1, 8u));
        return;
    default:
        bell(a, s);
        return;
    }
}

void slcan_adapter_input(slcan_adapter *a, const char *bytes, size_t n, const slcan_sink *sink)
{
    if (a == NULL || bytes == NULL || sink == NULL) return;
    for (size_t i = 0; i < n; i++) {
        char b = bytes[i];
        if (b == '\n') continue;
        if (b == '\r') {
            if (a->overflow) {
                a->cnt.commands++;
                a->cnt.overlong++;
                bell(a, sink);
            } else {
                command(a, a->line, a->len, sink);
            }
            a->len = 0u;
            a->overflow = 0;
            continue;
        }
        if (a->len >= SLCAN_CMD_MAX) {
            a->overflow = 1;
            continue;
        }
        a->line[a->len++] = b;
    }
}

int slcan_adapter_encode_rx(const slcan_adapter *a, const slcan_frame *f, long timestamp_ms, char *buf, size_t len)
{
    if (a == NULL) return SLCAN_ERR_BUF;
    if (!a->open) return 0;
    return slcan_encode(f, a->timestamps ? timestamp_ms : -1, buf, len);
}
