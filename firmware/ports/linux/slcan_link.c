/* SLCAN session between a host byte stream and the board's frame queues (see slcan_link.h). */
#include "slcan_link.h"

#include <string.h>

static int g_virtual_clock;

void slcan_link_virtual_clock(int on) { g_virtual_clock = on != 0; }

static void out_append(slcan_link *l, const char *b, size_t n)
{
    if (l->out_len + n > sizeof l->out) {
        l->out_overflow = 1;
        return;
    }
    memcpy(l->out + l->out_len, b, n);
    l->out_len += n;
}

static void on_reply(void *ctx, const char *bytes, size_t n) { out_append((slcan_link *)ctx, bytes, n); }

static int on_frame(void *ctx, const slcan_frame *sf)
{
    slcan_link *l = (slcan_link *)ctx;
    nsm_can_frame f;
    memset(&f, 0, sizeof f);
    if (l->virtual_clock && sf->extended && !sf->remote && sf->id == NSM_SIM_CLOCK_ID) {
        f.id = NSM_SIM_CLOCK_MARK; /* the tick loop stops taking frames here and runs one tick */
    } else if (sf->extended || sf->remote) {
        /* On the bus, but not for an 11-bit data-frame protocol: the board's filter drops it. */
        l->stats->rx_ignored++;
        return 0;
    } else {
        f.id = sf->id;
        f.dlc = sf->dlc;
        memcpy(f.data, sf->data, sizeof f.data);
    }
    if (frame_queue_push(l->rx, &f) != 0) {
        l->stats->rx_dropped++;
        l->rx_overflow = 1;
        return -1;
    }
    if (f.id != NSM_SIM_CLOCK_MARK) l->stats->rx_frames++;
    return 0;
}

static uint8_t on_status(void *ctx)
{
    slcan_link *l = (slcan_link *)ctx;
    uint8_t fl = 0u;
    if (l->rx_overflow) fl |= SLCAN_F_RX_FIFO_FULL;
    if (l->out_overflow) fl |= SLCAN_F_DATA_OVERRUN;
    /* Lawicel clears the flags when they are read. */
    l->rx_overflow = 0;
    l->out_overflow = 0;
    return fl;
}

void slcan_link_init(slcan_link *l, transport_stats *stats)
{
    memset(l, 0, sizeof *l);
    l->stats = stats;
    l->virtual_clock = g_virtual_clock;
    slcan_adapter_init(&l->ad);
}

void slcan_link_reset(slcan_link *l)
{
    slcan_adapter_init(&l->ad);
    l->out_len = 0u;
    l->rx_overflow = 0;
    l->out_overflow = 0;
}

void slcan_link_input(slcan_link *l, const char *bytes, size_t n, frame_queue *rx)
{
    slcan_sink sink;
    uint32_t cmds = l->ad.cnt.commands;
    uint32_t errs = l->ad.cnt.errors;
    sink.ctx = l;
    sink.frame = on_frame;
    sink.reply = on_reply;
    sink.status = on_status;
    l->rx = rx;
    slcan_adapter_input(&l->ad, bytes, n, &sink);
    l->stats->host_commands += l->ad.cnt.commands - cmds;
    l->stats->host_errors += l->ad.cnt.errors - errs;
}

void slcan_link_board_frames(slcan_link *l, frame_queue *tx, uint64_t now_us)
{
    nsm_can_frame f;
    while (frame_queue_pop(tx, &f)) {
        slcan_frame sf;
        char line[SLCAN_FRAME_LINE_MAX];
        int n;
        memset(&sf, 0, sizeof sf);
        sf.id = f.id;
        if (l->virtual_clock && f.id == NSM_SIM_CLOCK_ACK_MARK) {
            sf.id = NSM_SIM_CLOCK_ACK_ID;
            sf.extended = 1u;
        }
        sf.dlc = f.dlc > 8u ? 8u : f.dlc;
        memcpy(sf.data, f.data, sizeof sf.data);
        n = slcan_adapter_encode_rx(&l->ad, &sf, (long)((now_us / 1000u) % 60000u), line, sizeof line);
        if (n <= 0 || l->out_len + (size_t)n > sizeof l->out) {
            if (n > 0) l->out_overflow = 1;
            l->stats->tx_dropped++;
            continue;
        }
        out_append(l, line, (size_t)n);
        l->stats->tx_frames++;
    }
}

void slcan_link_consume(slcan_link *l, size_t n)
{
    if (n >= l->out_len) {
        l->out_len = 0u;
        return;
    }
    memmove(l->out, l->out + n, l->out_len - n);
    l->out_len -= n;
}
