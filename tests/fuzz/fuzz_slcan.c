/**
 * @file fuzz_slcan.c
 * libFuzzer harness of the SLCAN byte parsers of the host ports: the codec
 * and adapter emulation (firmware/ports/common/slcan.h: slcan_decode,
 * slcan_encode, slcan_adapter_input, slcan_adapter_encode_rx) and the Linux
 * port's session between a pty/TCP byte stream and the board's frame queues
 * (firmware/ports/linux/slcan_link.h: slcan_link_input,
 * slcan_link_board_frames, slcan_link_consume, slcan_link_reset). None of it
 * depends on NSM_FIXED: built once (the "[float]" in a failure message is
 * only the default scalar header's name).
 *
 * The checks compare the code against an independent model written from the
 * header comments (reference decoder, snprintf-based encoder, a Lawicel
 * command table and the link's output buffer, flags and queues):
 *  - slcan_decode on every '\r'-separated piece of the stream and on the
 *    whole stream: accepts exactly the lines the reference accepts (with and
 *    without a time stamp pointer; a stamp without one is SLCAN_ERR_LEN),
 *    gives the same frame and stamp, ERR_TYPE exactly when the first
 *    character is not t/T/r/R, a listed error code otherwise, *f untouched
 *    on error; every decoded frame has dlc <= 8 and an 11/29-bit id, and
 *    slcan_encode of it writes the reference's upper-case line, which decodes
 *    to the same frame (the stamp as stamp % 60000);
 *  - slcan_encode of arbitrary frames / stamps / buffer sizes: the reference
 *    line or a documented refusal (DLC, id, buffer), the buffer untouched
 *    unless the line fits;
 *  - slcan_adapter_input over the stream cut into chunks (sizes from the
 *    first byte): the replies, frames handed to the sink, status reads,
 *    counters, session state and pending line equal the model's for the
 *    unchunked stream; a frame reaches the sink only while open and not
 *    listen-only, is valid and round-trips; a refusing sink gets '\a';
 *  - slcan_link_input interleaved with board frames (slcan_link_board_frames,
 *    arbitrary ids and DLCs, jumping time), partial reads of the output
 *    (slcan_link_consume), board-side pops of the RX queue and session resets:
 *    after every step the output buffer is byte-for-byte the model's (whole
 *    replies and 't' lines, time stamps (now_us / 1000) % 60000 under Z1,
 *    what does not fit dropped whole, never past SLCAN_LINK_OUT_CAP), the
 *    RX queue holds the model's frames (only standard data frames, dlc <= 8,
 *    id <= 0x7FF) and never more than its limit, F reports RX_FIFO_FULL /
 *    DATA_OVERRUN since the last F and clears them, every transport counter
 *    matches, the TX queue is emptied;
 *  - NULL arguments: SLCAN_ERR_BUF or nothing happens.
 * ASan/UBSan catch out-of-bounds accesses and undefined behaviour on the way.
 *
 * Input: [c0][c1][c2][c3] then the byte stream (at most STREAM_MAX bytes used).
 *  c0 bits 0-2 adapter chunking, bits 3-5 link chunking {1, 2, 3, 7, 16, 41, whole, random 1..64};
 *     bit 6 the adapter's status callback is NULL; bit 7 NULL-argument checks.
 *  c1 bits 0-2 RX queue limit {1, 2, 3, 5, 8, 64, 1024, 1024}; bits 3-4 output consumed after each
 *     chunk {never, all, a random part, a random part one chunk in four}; bits 5-6 board frames per chunk
 *     {0, 1, 0..3, 0..15}; bit 7 the board pops 0..3 RX frames per chunk.
 *  c2 seed of the PRNG (chunk sizes, sink refusals, board frames, time, resets, encoder inputs).
 *  c3 flags the adapter's status callback returns.
 */
#include <limits.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fuzz_util.h"
#include "slcan.h"
#include "slcan_link.h"

#define STREAM_MAX 4096u
#define REPLY_MAX (3u * STREAM_MAX + 16u) /* at most 6 reply bytes ("V0101\r") per 2 input bytes */
#define FRAMES_MAX (STREAM_MAX / 2u)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* ---------------------------------------------------------------- PRNG (xorshift32) */
static uint32_t rng_state;
static uint32_t rng(void)
{
    uint32_t x = rng_state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    rng_state = x;
    return x;
}

/* ---------------------------------------------------------------- reference codec */
static int ref_hex(unsigned char c)
{
    static const char digits[] = "0123456789abcdef";
    const char *p;
    if (c >= 'A' && c <= 'F') c = (unsigned char)(c - 'A' + 'a');
    if (c == 0u) return -1;
    p = strchr(digits, c);
    return p != NULL ? (int)(p - digits) : -1;
}

static int ref_hex_n(const unsigned char *s, size_t n, uint32_t *v)
{
    uint32_t x = 0u;
    size_t i;
    for (i = 0; i < n; i++) {
        int h = ref_hex(s[i]);
        if (h < 0) return 0;
        x = x * 16u + (uint32_t)h;
    }
    *v = x;
    return 1;
}

/* 1 if s[0..n) is a frame line (a 4-digit stamp only if allow_ts), with the frame in *f and the stamp (or -1). */
static int ref_decode(const unsigned char *s, size_t n, int allow_ts, slcan_frame *f, long *ts)
{
    size_t id_digits;
    size_t need;
    size_t i;
    uint32_t v;
    memset(f, 0, sizeof *f);
    *ts = -1;
    if (n == 0u) return 0;
    if (s[0] != 't' && s[0] != 'T' && s[0] != 'r' && s[0] != 'R') return 0;
    f->extended = (uint8_t)(s[0] == 'T' || s[0] == 'R');
    f->remote = (uint8_t)(s[0] == 'r' || s[0] == 'R');
    id_digits = f->extended ? 8u : 3u;
    if (n < 2u + id_digits) return 0;
    if (!ref_hex_n(s + 1, id_digits, &f->id)) return 0;
    if (f->id > (f->extended ? 0x1FFFFFFFu : 0x7FFu)) return 0;
    if (s[1u + id_digits] < '0' || s[1u + id_digits] > '8') return 0;
    f->dlc = (uint8_t)(s[1u + id_digits] - '0');
    need = 2u + id_digits + (f->remote ? 0u : 2u * (size_t)f->dlc);
    if (n == need + 4u && allow_ts) {
        if (!ref_hex_n(s + need, 4u, &v)) return 0;
        *ts = (long)v;
    } else if (n != need) {
        return 0;
    }
    for (i = 0; !f->remote && i < f->dlc; i++) {
        if (!ref_hex_n(s + 2u + id_digits + 2u * i, 2u, &v)) return 0;
        f->data[i] = (uint8_t)v;
    }
    return 1;
}

/* The line slcan_encode must write (valid frame: dlc <= 8, id in range). */
static size_t ref_encode(const slcan_frame *f, long ts, char *out, size_t cap)
{
    char type = f->remote ? (f->extended ? 'R' : 'r') : (f->extended ? 'T' : 't');
    size_t k;
    unsigned i;
    int w = f->extended ? snprintf(out, cap, "%c%08lX%u", type, (unsigned long)f->id, (unsigned)f->dlc)
                        : snprintf(out, cap, "%c%03lX%u", type, (unsigned long)f->id, (unsigned)f->dlc);
    FUZZ_CHECK(w > 0);
    k = (size_t)w;
    for (i = 0; !f->remote && i < f->dlc; i++) k += (size_t)snprintf(out + k, cap - k, "%02X", (unsigned)f->data[i]);
    if (ts >= 0) k += (size_t)snprintf(out + k, cap - k, "%04lX", (unsigned long)(ts % 60000L));
    k += (size_t)snprintf(out + k, cap - k, "\r");
    FUZZ_CHECK(k < cap);
    return k;
}

/* The promised fields: id, dlc, type, and the data bytes a data frame carries. */
static int same_frame(const slcan_frame *a, const slcan_frame *b)
{
    return a->id == b->id && a->dlc == b->dlc && a->extended == b->extended && a->remote == b->remote
        && a->dlc <= 8u && (a->remote || memcmp(a->data, b->data, a->dlc) == 0);
}

static void check_frame_valid(const slcan_frame *f)
{
    FUZZ_CHECK(f->dlc <= 8u);
    FUZZ_CHECK(f->extended <= 1u && f->remote <= 1u);
    FUZZ_CHECK(f->id <= (f->extended ? 0x1FFFFFFFu : 0x7FFu));
}

/* slcan_encode of a valid frame: the reference line; exactly len + 1 bytes suffice; it decodes back. */
static void check_roundtrip(const slcan_frame *f, long ts)
{
    char buf[SLCAN_FRAME_LINE_MAX + 8u];
    char ref[64];
    char small[SLCAN_FRAME_LINE_MAX];
    size_t rn = ref_encode(f, ts, ref, sizeof ref);
    slcan_frame g;
    long ts2 = 777;
    int n;
    memset(buf, 0x55, sizeof buf);
    n = slcan_encode(f, ts, buf, sizeof buf);
    FUZZ_CHECK(n > 0 && (size_t)n == rn && rn + 1u <= SLCAN_FRAME_LINE_MAX);
    FUZZ_CHECK(memcmp(buf, ref, rn) == 0 && buf[rn] == '\0');
    /* The exact size works, one byte less is refused without a write. */
    FUZZ_CHECK(slcan_encode(f, ts, small, rn + 1u) == n && memcmp(small, ref, rn + 1u) == 0);
    memset(small, 0x55, sizeof small);
    FUZZ_CHECK(slcan_encode(f, ts, small, rn) == SLCAN_ERR_BUF);
    FUZZ_CHECK(small[0] == 0x55 && small[rn - 1u] == 0x55);
    /* Decodes to the same frame and the stamp modulo 60000. */
    FUZZ_CHECK(slcan_decode(buf, rn - 1u, &g, &ts2) == SLCAN_OK);
    FUZZ_CHECK(same_frame(&g, f));
    FUZZ_CHECK(ts2 == (ts < 0 ? -1L : ts % 60000L));
}

/* ---------------------------------------------------------------- slcan_decode on one line */
static const int decode_errors[] = {SLCAN_ERR_TYPE, SLCAN_ERR_LEN, SLCAN_ERR_HEX, SLCAN_ERR_ID, SLCAN_ERR_DLC};

static int is_decode_error(int rc)
{
    size_t i;
    for (i = 0; i < sizeof decode_errors / sizeof decode_errors[0]; i++) {
        if (rc == decode_errors[i]) return 1;
    }
    return 0;
}

static void check_decode(const unsigned char *s, size_t n)
{
    unsigned char sentinel[sizeof(slcan_frame)];
    slcan_frame f;
    slcan_frame rf;
    long ts = 12345;
    long rts;
    int type_ok = n > 0u && (s[0] == 't' || s[0] == 'T' || s[0] == 'r' || s[0] == 'R');
    int rc;
    int ok;
    memset(sentinel, 0xA5, sizeof sentinel);
    memset(&f, 0xA5, sizeof f); /* every byte, padding included: compared with memcmp */
    rc = slcan_decode((const char *)s, n, &f, &ts);
    ok = ref_decode(s, n, 1, &rf, &rts);
    FUZZ_CHECK((rc == SLCAN_OK) == ok);
    if (ok) {
        FUZZ_CHECK(same_frame(&f, &rf) && ts == rts);
        check_frame_valid(&f);
        FUZZ_CHECK(ts >= -1 && ts <= 0xFFFF);
        check_roundtrip(&f, ts);
        check_roundtrip(&f, -1);
    } else {
        FUZZ_CHECK(is_decode_error(rc));
        FUZZ_CHECK((rc == SLCAN_ERR_TYPE) == !type_ok);
        FUZZ_CHECK(memcmp(&f, sentinel, sizeof f) == 0);
    }
    /* Without a stamp pointer a stamped line is SLCAN_ERR_LEN. */
    memset(&f, 0xA5, sizeof f);
    rc = slcan_decode((const char *)s, n, &f, NULL);
    if (ok && rts >= 0) {
        FUZZ_CHECK(rc == SLCAN_ERR_LEN);
        FUZZ_CHECK(memcmp(&f, sentinel, sizeof f) == 0);
    } else if (ok) {
        FUZZ_CHECK(rc == SLCAN_OK && same_frame(&f, &rf));
    } else {
        FUZZ_CHECK(is_decode_error(rc) && (rc == SLCAN_ERR_TYPE) == !type_ok);
        FUZZ_CHECK(memcmp(&f, sentinel, sizeof f) == 0);
    }
}

/* ---------------------------------------------------------------- slcan_encode of arbitrary frames */
static void check_encode_arbitrary(void)
{
    slcan_frame f;
    char buf[SLCAN_FRAME_LINE_MAX + 8u];
    char ref[64];
    uint32_t r = rng();
    long ts;
    size_t len = rng() % (SLCAN_FRAME_LINE_MAX + 8u);
    size_t i;
    int dlc_bad, id_bad, rc;
    memset(&f, 0, sizeof f);
    f.extended = (uint8_t)((r & 1u) ? (r >> 8) & 0xFFu : 0u); /* any non-zero value means extended */
    f.remote = (uint8_t)((r & 2u) ? (r >> 16) & 0xFFu : 0u);
    switch ((r >> 2) & 3u) {
    case 0: f.id = rng() & 0x7FFu; break;
    case 1: f.id = rng() & 0x1FFFFFFFu; break;
    case 2: f.id = (r & 1u ? 0x1FFFFFFFu : 0x7FFu) + (rng() & 1u); break;
    default: f.id = rng(); break;
    }
    f.dlc = (uint8_t)(((r >> 4) & 1u) ? rng() : rng() % 10u);
    for (i = 0; i < 8u; i++) f.data[i] = (uint8_t)rng();
    switch ((r >> 5) & 3u) {
    case 0: ts = -1; break;
    case 1: ts = (long)(rng() % 70000u); break;
    case 2: ts = -(long)(rng() & 0x7FFFFFFFu) - 1; break;
    default: ts = (r & 0x80u) ? LONG_MAX : (long)(rng() & 0x7FFFFFFFu); break;
    }
    dlc_bad = f.dlc > 8u;
    id_bad = f.id > (f.extended ? 0x1FFFFFFFu : 0x7FFu);
    memset(buf, 0x55, sizeof buf);
    rc = slcan_encode(&f, ts, buf, len);
    if (dlc_bad || id_bad) {
        FUZZ_CHECK((dlc_bad && rc == SLCAN_ERR_DLC) || (id_bad && rc == SLCAN_ERR_ID) || rc == SLCAN_ERR_BUF);
        for (i = 0; i < sizeof buf; i++) FUZZ_CHECK(buf[i] == 0x55);
        return;
    }
    {
        size_t rn = ref_encode(&f, ts, ref, sizeof ref);
        if (len < rn + 1u) {
            FUZZ_CHECK(rc == SLCAN_ERR_BUF);
            for (i = 0; i < sizeof buf; i++) FUZZ_CHECK(buf[i] == 0x55);
        } else {
            FUZZ_CHECK(rc == (int)rn && memcmp(buf, ref, rn + 1u) == 0);
            for (i = rn + 1u; i < sizeof buf; i++) FUZZ_CHECK(buf[i] == 0x55);
        }
    }
    /* The adapter forwards only while open, with its stamp only under Z1. */
    {
        slcan_adapter a;
        slcan_frame g = f;
        g.extended = g.extended ? 1u : 0u;
        g.remote = g.remote ? 1u : 0u;
        slcan_adapter_init(&a);
        FUZZ_CHECK(slcan_adapter_encode_rx(&a, &g, ts, buf, sizeof buf) == 0);
        a.open = 1;
        a.timestamps = (int)(r >> 31);
        rc = slcan_adapter_encode_rx(&a, &g, ts, buf, sizeof buf);
        FUZZ_CHECK(rc > 0 && (size_t)rc == ref_encode(&g, a.timestamps ? ts : -1, ref, sizeof ref));
        FUZZ_CHECK(memcmp(buf, ref, (size_t)rc + 1u) == 0);
    }
}

/* ---------------------------------------------------------------- model of the adapter (header comments) */
enum { M_ADAPTER, M_LINK };

typedef struct {
    int kind;
    int open, listen_only, timestamps, bitrate_code;
    slcan_adapter_counters cnt;
    uint32_t total_commands, total_errors; /* never reset (the link's transport counters) */
    unsigned char line[SLCAN_CMD_MAX];
    size_t len;
    int overflow;
} model;

static void model_init(model *m, int kind, int keep_totals)
{
    uint32_t tc = m->total_commands;
    uint32_t te = m->total_errors;
    memset(m, 0, sizeof *m);
    m->kind = kind;
    m->bitrate_code = -1;
    if (keep_totals) {
        m->total_commands = tc;
        m->total_errors = te;
    }
}

/* What the sink/link sees: per kind, below. */
static int model_sink_frame(model *m, const slcan_frame *f);
static uint8_t model_sink_status(model *m);
static void model_sink_reply(model *m, const char *s);

static void model_bell(model *m)
{
    m->cnt.errors++;
    m->total_errors++;
    model_sink_reply(m, "\a");
}

static void model_ok(model *m) { model_sink_reply(m, "\r"); }

static int all_hex(const unsigned char *p, size_t n)
{
    uint32_t v;
    return ref_hex_n(p, n, &v);
}

static void model_line(model *m)
{
    const unsigned char *c = m->line;
    size_t n = m->len;
    m->cnt.commands++;
    m->total_commands++;
    if (m->overflow) {
        m->cnt.overlong++;
        model_bell(m);
        return;
    }
    if (n == 0u) {
        model_ok(m);
        return;
    }
    switch (c[0]) {
    case 't':
    case 'T':
    case 'r':
    case 'R': {
        slcan_frame f;
        long ts;
        if (!m->open || m->listen_only || !ref_decode(c, n, 0, &f, &ts) || model_sink_frame(m, &f) < 0) {
            model_bell(m);
            return;
        }
        m->cnt.frames++;
        model_sink_reply(m, f.extended ? "Z\r" : "z\r");
        return;
    }
    case 'S':
        if (n == 2u && c[1] >= '0' && c[1] <= '9' && !m->open) {
            m->bitrate_code = c[1] - '0';
            model_ok(m);
        } else {
            model_bell(m);
        }
        return;
    case 's':
        if (n == 5u && all_hex(c + 1, 4u) && !m->open) {
            m->bitrate_code = 100;
            model_ok(m);
        } else {
            model_bell(m);
        }
        return;
    case 'O':
    case 'L':
        if (n == 1u && !m->open) {
            m->open = 1;
            m->listen_only = c[0] == 'L';
            model_ok(m);
        } else {
            model_bell(m);
        }
        return;
    case 'C':
        if (n == 1u && m->open) {
            m->open = 0;
            m->listen_only = 0;
            model_ok(m);
        } else {
            model_bell(m);
        }
        return;
    case 'V':
    case 'v':
    case 'N':
        if (n != 1u) model_bell(m);
        else model_sink_reply(m, c[0] == 'V' ? "V0101\r" : c[0] == 'v' ? "v0101\r" : "NNSM1\r");
        return;
    case 'F':
        if (n == 1u && m->open) {
            /* The flags are read (and, on the link, cleared) only when they are reported. */
            char r[8];
            (void)snprintf(r, sizeof r, "F%02X\r", (unsigned)model_sink_status(m));
            model_sink_reply(m, r);
        } else {
            model_bell(m);
        }
        return;
    case 'Z':
        if (n == 2u && (c[1] == '0' || c[1] == '1') && !m->open) {
            m->timestamps = c[1] == '1';
            model_ok(m);
        } else {
            model_bell(m);
        }
        return;
    case 'M':
    case 'm':
        if (n == 9u && all_hex(c + 1, 8u) && !m->open) model_ok(m);
        else model_bell(m);
        return;
    default:
        model_bell(m);
        return;
    }
}

static void model_byte(model *m, unsigned char b)
{
    if (b == '\n') return;
    if (b == '\r') {
        model_line(m);
        m->len = 0u;
        m->overflow = 0;
        return;
    }
    if (m->len == SLCAN_CMD_MAX) {
        m->overflow = 1;
        return;
    }
    m->line[m->len++] = b;
}

/* The adapter's session agrees with the model (state, counters, pending line). */
static void check_session(const slcan_adapter *a, const model *m)
{
    FUZZ_CHECK(a->len <= SLCAN_CMD_MAX);
    FUZZ_CHECK(!!a->open == m->open && !!a->listen_only == m->listen_only && !!a->timestamps == m->timestamps);
    FUZZ_CHECK(a->bitrate_code == m->bitrate_code);
    FUZZ_CHECK(a->cnt.commands == m->cnt.commands && a->cnt.frames == m->cnt.frames);
    FUZZ_CHECK(a->cnt.errors == m->cnt.errors && a->cnt.overlong == m->cnt.overlong);
    FUZZ_CHECK(a->len == m->len && !!a->overflow == m->overflow);
    FUZZ_CHECK(memcmp(a->line, m->line, m->len) == 0);
}

/* ---------------------------------------------------------------- pass A: bare adapter, custom sink */
typedef struct {
    char replies[REPLY_MAX];
    size_t replies_len;
    slcan_frame frames[FRAMES_MAX];
    size_t n_frames;
    uint32_t refuse_pattern; /* frame call k is refused if bit k % 32 is set */
    uint32_t status_calls;
    uint8_t status_value;
} a_side;

static a_side act_a, exp_a;
static slcan_adapter adapter;
static model model_a;

static void log_reply(a_side *s, const char *b, size_t n)
{
    FUZZ_CHECK(s->replies_len + n <= sizeof s->replies);
    memcpy(s->replies + s->replies_len, b, n);
    s->replies_len += n;
}

static int log_frame(a_side *s, const slcan_frame *f)
{
    size_t k = s->n_frames;
    FUZZ_CHECK(k < FRAMES_MAX);
    s->frames[k] = *f;
    s->n_frames++;
    if ((s->refuse_pattern >> (k % 32u)) & 1u) return -(int)(1u + k % 3u); /* any negative value: queue full */
    return 0;
}

static int a_frame(void *ctx, const slcan_frame *f)
{
    /* Only while open and not listen-only, only valid frames, and each one re-encodes. */
    FUZZ_CHECK(ctx == &act_a);
    FUZZ_CHECK(adapter.open && !adapter.listen_only);
    check_frame_valid(f);
    check_roundtrip(f, -1);
    return log_frame(&act_a, f);
}

static void a_reply(void *ctx, const char *bytes, size_t n)
{
    FUZZ_CHECK(ctx == &act_a && bytes != NULL && n > 0u);
    log_reply(&act_a, bytes, n);
}

static uint8_t a_status(void *ctx)
{
    FUZZ_CHECK(ctx == &act_a);
    act_a.status_calls++;
    return act_a.status_value;
}

/* ---------------------------------------------------------------- pass B: the link and its model */
typedef struct {
    char out[SLCAN_LINK_OUT_CAP];
    size_t out_len;
    int rx_overflow, out_overflow;
    nsm_can_frame fifo[FRAME_QUEUE_CAP];
    uint32_t head, tail, limit;
    transport_stats st;
} link_model;

static slcan_link link_;
static frame_queue rxq, txq;
static transport_stats stats;
static link_model lm;
static model model_b;

static void lm_append(const char *b, size_t n)
{
    if (lm.out_len + n > sizeof lm.out) {
        lm.out_overflow = 1;
        return;
    }
    memcpy(lm.out + lm.out_len, b, n);
    lm.out_len += n;
}

static int model_sink_frame(model *m, const slcan_frame *f)
{
    if (m->kind == M_ADAPTER) return log_frame(&exp_a, f);
    if (f->extended || f->remote) {
        lm.st.rx_ignored++;
        return 0;
    }
    if (lm.head - lm.tail >= lm.limit) {
        lm.st.rx_dropped++;
        lm.rx_overflow = 1;
        return -1;
    }
    {
        nsm_can_frame *q = &lm.fifo[lm.head % FRAME_QUEUE_CAP];
        memset(q, 0, sizeof *q);
        q->id = f->id;
        q->dlc = f->dlc;
        memcpy(q->data, f->data, sizeof q->data);
    }
    lm.head++;
    lm.st.rx_frames++;
    return 0;
}

static uint8_t model_sink_status(model *m)
{
    uint8_t fl = 0u;
    if (m->kind == M_ADAPTER) {
        exp_a.status_calls++;
        return exp_a.status_value;
    }
    if (lm.rx_overflow) fl |= SLCAN_F_RX_FIFO_FULL;
    if (lm.out_overflow) fl |= SLCAN_F_DATA_OVERRUN;
    lm.rx_overflow = 0;
    lm.out_overflow = 0;
    return fl;
}

static void model_sink_reply(model *m, const char *s)
{
    if (m->kind == M_ADAPTER) log_reply(&exp_a, s, strlen(s));
    else lm_append(s, strlen(s));
}

static void check_link(void)
{
    FUZZ_CHECK(link_.out_len <= SLCAN_LINK_OUT_CAP);
    FUZZ_CHECK(link_.out_len == lm.out_len && memcmp(link_.out, lm.out, lm.out_len) == 0);
    FUZZ_CHECK(!!link_.rx_overflow == lm.rx_overflow && !!link_.out_overflow == lm.out_overflow);
    FUZZ_CHECK(stats.rx_frames == lm.st.rx_frames && stats.rx_dropped == lm.st.rx_dropped);
    FUZZ_CHECK(stats.rx_ignored == lm.st.rx_ignored && stats.tx_frames == lm.st.tx_frames);
    FUZZ_CHECK(stats.tx_dropped == lm.st.tx_dropped && stats.host_connects == 0u);
    FUZZ_CHECK(stats.host_commands == model_b.total_commands && stats.host_errors == model_b.total_errors);
    /* The bounded RX queue: never above its limit, the model's frames. */
    FUZZ_CHECK(frame_queue_count(&rxq) <= rxq.limit && rxq.limit == lm.limit);
    FUZZ_CHECK(frame_queue_count(&rxq) == lm.head - lm.tail);
    FUZZ_CHECK(rxq.refused == lm.st.rx_dropped);
    check_session(&link_.ad, &model_b);
}

static void link_pop(unsigned k)
{
    nsm_can_frame f;
    while (k-- > 0u) {
        int got = frame_queue_pop(&rxq, &f);
        FUZZ_CHECK(got == (lm.head != lm.tail));
        if (!got) return;
        {
            const nsm_can_frame *e = &lm.fifo[lm.tail % FRAME_QUEUE_CAP];
            FUZZ_CHECK(f.id <= 0x7FFu && f.dlc <= 8u);
            FUZZ_CHECK(f.id == e->id && f.dlc == e->dlc && memcmp(f.data, e->data, f.dlc) == 0);
        }
        lm.tail++;
    }
}

/* n board frames (mostly protocol-like: 11-bit ids, DLC 0..8; some ids above 0x7FF or DLCs above 8). */
static void link_board_frames(unsigned n, uint64_t now_us)
{
    unsigned i;
    for (i = 0; i < n; i++) {
        nsm_can_frame f;
        uint32_t r = rng();
        unsigned j;
        long ts = (long)((now_us / 1000u) % 60000u);
        memset(&f, 0, sizeof f);
        f.id = (r & 0xF0u) == 0u ? rng() : (r & 0xF00u) == 0u ? rng() & 0xFFFu : rng() & 0x7FFu;
        f.dlc = (uint8_t)((r & 0x7000u) == 0u ? (r >> 16) & 0xFFu : (r >> 16) % 9u);
        for (j = 0; j < 8u; j++) f.data[j] = (uint8_t)rng();
        FUZZ_CHECK(frame_queue_push(&txq, &f) == 0);
        /* Model: dropped while closed or for an id SLCAN cannot carry; else a whole line or nothing. */
        if (!model_b.open || f.id > 0x7FFu) {
            lm.st.tx_dropped++;
        } else {
            slcan_frame sf;
            char line[64];
            size_t n_line;
            slcan_frame back;
            long back_ts;
            memset(&sf, 0, sizeof sf);
            sf.id = f.id;
            sf.dlc = f.dlc > 8u ? 8u : f.dlc;
            memcpy(sf.data, f.data, sizeof sf.data);
            n_line = ref_encode(&sf, model_b.timestamps ? ts : -1, line, sizeof line);
            /* What the host gets decodes back to the board's frame. */
            FUZZ_CHECK(slcan_decode(line, n_line - 1u, &back, &back_ts) == SLCAN_OK && same_frame(&back, &sf));
            FUZZ_CHECK(back_ts == (model_b.timestamps ? ts : -1L));
            if (lm.out_len + n_line > sizeof lm.out) {
                lm.out_overflow = 1;
                lm.st.tx_dropped++;
            } else {
                lm_append(line, n_line);
                lm.st.tx_frames++;
            }
        }
    }
    slcan_link_board_frames(&link_, &txq, now_us);
    FUZZ_CHECK(frame_queue_count(&txq) == 0u);
}

static void link_consume(size_t n)
{
    slcan_link_consume(&link_, n);
    if (n >= lm.out_len) {
        lm.out_len = 0u;
    } else {
        memmove(lm.out, lm.out + n, lm.out_len - n);
        lm.out_len -= n;
    }
}

/* ---------------------------------------------------------------- driver */
static size_t chunk_len(unsigned mode, size_t left)
{
    static const size_t fixed[] = {1u, 2u, 3u, 7u, 16u, 41u};
    size_t k;
    if (mode < 6u) k = fixed[mode];
    else if (mode == 6u) k = left;
    else k = 1u + rng() % 64u;
    return k < left ? k : left;
}

static void run_adapter(const unsigned char *s, size_t n, uint8_t c0, uint8_t c3)
{
    slcan_sink sink;
    size_t pos = 0u;
    size_t i;
    act_a.replies_len = 0u;
    act_a.n_frames = 0u;
    act_a.status_calls = 0u;
    act_a.refuse_pattern = (rng() & 1u) ? 0u : rng() & rng();
    act_a.status_value = c3;
    exp_a.replies_len = 0u;
    exp_a.n_frames = 0u;
    exp_a.status_calls = 0u;
    exp_a.refuse_pattern = act_a.refuse_pattern;
    exp_a.status_value = (c0 & 0x40u) ? 0u : c3; /* NULL status callback: flags 0 */
    sink.ctx = &act_a;
    sink.frame = a_frame;
    sink.reply = a_reply;
    sink.status = (c0 & 0x40u) ? NULL : a_status;
    slcan_adapter_init(&adapter);
    model_init(&model_a, M_ADAPTER, 0);
    check_session(&adapter, &model_a);
    while (pos < n) {
        size_t k = chunk_len(c0 & 7u, n - pos);
        slcan_adapter_input(&adapter, (const char *)s + pos, k, &sink);
        FUZZ_CHECK(adapter.len <= SLCAN_CMD_MAX);
        pos += k;
    }
    slcan_adapter_input(&adapter, (const char *)s, 0u, &sink); /* no bytes: nothing happens */
    for (i = 0; i < n; i++) model_byte(&model_a, s[i]);
    check_session(&adapter, &model_a);
    FUZZ_CHECK(act_a.replies_len == exp_a.replies_len && memcmp(act_a.replies, exp_a.replies, exp_a.replies_len) == 0);
    FUZZ_CHECK(act_a.n_frames == exp_a.n_frames);
    for (i = 0; i < exp_a.n_frames; i++) FUZZ_CHECK(same_frame(&act_a.frames[i], &exp_a.frames[i]));
    FUZZ_CHECK(act_a.status_calls == ((c0 & 0x40u) ? 0u : exp_a.status_calls));
    /* One reply per line: '\r'-terminated replies or a bell, as many as lines. */
    {
        uint32_t ends = 0u;
        for (i = 0; i < act_a.replies_len; i++) ends += act_a.replies[i] == '\r' || act_a.replies[i] == '\a';
        FUZZ_CHECK(ends == adapter.cnt.commands);
    }
}

static void run_link(const unsigned char *s, size_t n, uint8_t c0, uint8_t c1)
{
    static const uint32_t limits[] = {1u, 2u, 3u, 5u, 8u, 64u, FRAME_QUEUE_CAP, FRAME_QUEUE_CAP};
    size_t pos = 0u;
    uint64_t now_us = ((uint64_t)rng() << 20) | rng();
    unsigned consume = (c1 >> 3) & 3u;
    unsigned board = (c1 >> 5) & 3u;
    memset(&stats, 0, sizeof stats);
    slcan_link_init(&link_, &stats);
    frame_queue_reset(&rxq);
    frame_queue_reset(&txq);
    rxq.limit = limits[c1 & 7u];
    memset(&lm, 0, offsetof(link_model, fifo));
    lm.head = lm.tail = 0u;
    lm.limit = rxq.limit;
    memset(&lm.st, 0, sizeof lm.st);
    model_init(&model_b, M_LINK, 0);
    check_link();
    do {
        size_t k = chunk_len((c0 >> 3) & 7u, n - pos);
        size_t i;
        slcan_link_input(&link_, (const char *)s + pos, k, &rxq);
        FUZZ_CHECK(link_.rx == &rxq);
        for (i = 0; i < k; i++) model_byte(&model_b, s[pos + i]);
        pos += k;
        check_link();
        /* The board's frames towards the host. */
        {
            unsigned nb = board == 0u ? 0u : board == 1u ? 1u : board == 2u ? rng() % 4u : rng() % 16u;
            link_board_frames(nb, now_us);
        }
        /* The board takes frames from its RX queue. */
        if (c1 & 0x80u) {
            link_pop(rng() % 4u);
        }
        /* The host reads (part of) the output. */
        if (consume == 1u) link_consume(lm.out_len);
        else if (consume == 2u || (consume == 3u && (rng() & 3u) == 0u)) link_consume(rng() % (lm.out_len + 2u));
        /* Now and then the host goes away: closed channel, empty output, counters kept. */
        if ((rng() & 63u) == 0u) {
            slcan_link_reset(&link_);
            model_init(&model_b, M_LINK, 1);
            lm.out_len = 0u;
            lm.rx_overflow = 0;
            lm.out_overflow = 0;
        }
        check_link();
        /* Time: milliseconds, sometimes a jump of up to ~70 min (the stamp wraps at 60 s). */
        now_us += (rng() & 7u) == 0u ? (uint64_t)rng() : rng() % 20000u;
    } while (pos < n);
    link_pop(FRAME_QUEUE_CAP + 1u);
    check_link();
}

static void check_null_arguments(const unsigned char *s, size_t n)
{
    slcan_frame f;
    long ts;
    char buf[SLCAN_FRAME_LINE_MAX];
    slcan_adapter a, before;
    slcan_sink sink = {&act_a, a_frame, a_reply, a_status};
    size_t i;
    memset(&f, 0, sizeof f);
    FUZZ_CHECK(slcan_decode(NULL, n, &f, &ts) == SLCAN_ERR_BUF);
    FUZZ_CHECK(slcan_decode((const char *)s, n, NULL, &ts) == SLCAN_ERR_BUF);
    FUZZ_CHECK(slcan_encode(NULL, -1, buf, sizeof buf) == SLCAN_ERR_BUF);
    FUZZ_CHECK(slcan_encode(&f, -1, NULL, sizeof buf) == SLCAN_ERR_BUF);
    FUZZ_CHECK(slcan_adapter_encode_rx(NULL, &f, -1, buf, sizeof buf) == SLCAN_ERR_BUF);
    slcan_adapter_init(NULL);
    slcan_adapter_init(&a);
    a.open = 1;
    before = a;
    slcan_adapter_input(NULL, (const char *)s, n, &sink);
    slcan_adapter_input(&a, NULL, n, &sink);
    slcan_adapter_input(&a, (const char *)s, n, NULL);
    FUZZ_CHECK(memcmp(&a, &before, sizeof a) == 0);
    for (i = 0; i <= 8u; i++) FUZZ_CHECK(slcan_strerror(-(int)i) != NULL && slcan_strerror(-(int)i)[0] != '\0');
    FUZZ_CHECK(slcan_strerror((int)rng()) != NULL);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_in in = {data, size, 0};
    uint8_t c0 = fuzz_u8(&in);
    uint8_t c1 = fuzz_u8(&in);
    uint8_t c2 = fuzz_u8(&in);
    uint8_t c3 = fuzz_u8(&in);
    const unsigned char *s = data + in.pos;
    size_t n = size - in.pos;
    size_t start = 0u;
    size_t i;
    if (n > STREAM_MAX) n = STREAM_MAX;
    rng_state = 0x9E3779B9u ^ ((uint32_t)c2 << 8) ^ c1 ^ ((uint32_t)c0 << 16) ^ ((uint32_t)c3 << 24);

    /* Single lines: every '\r'-separated piece, and the whole stream. */
    for (i = 0; i <= n; i++) {
        if (i == n || s[i] == '\r') {
            check_decode(s + start, i - start);
            start = i + 1u;
        }
    }
    check_decode(s, n);
    for (i = 0; i < 4u; i++) check_encode_arbitrary();

    run_adapter(s, n, c0, c3);
    run_link(s, n, c0, c1);
    if (c0 & 0x80u) check_null_arguments(s, n);
    return 0;
}
