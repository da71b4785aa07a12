/**
 * @file slcan_link.h
 * Glue between a byte stream to the host (pty or TCP) and the board's frame
 * queues, over the pure SLCAN adapter of firmware/ports/common/slcan.h.
 * No OS includes: the pty and TCP adapter files only move bytes.
 *
 * Host -> board: command lines are answered like a Lawicel adapter; accepted
 * 't' frames go into the board's RX queue (extended 'T' and remote frames are
 * accepted on the bus, as a real adapter does, but the board's 11-bit
 * protocol ignores them: counted in rx_ignored).
 * Board -> host: while the host has the channel open (O/L), every frame the
 * board sends becomes a 't' line; otherwise it is dropped (a closed adapter
 * forwards nothing). Output waits in a bounded buffer; a frame that does
 * not fit is dropped whole (never a partial line).
 */
#ifndef SLCAN_LINK_H
#define SLCAN_LINK_H

#include <stddef.h>
#include <stdint.h>

#include "../common/frame_queue.h"
#include "../common/sim_clock.h"
#include "../common/slcan.h"
#include "transport.h"

/** Bytes of output buffered towards the host (about 70 ms of the board's traffic; like the small FIFO of a
 *  USB adapter: a host that does not read loses frames rather than getting them late). */
#define SLCAN_LINK_OUT_CAP 4096u

/** One host session. */
typedef struct {
    slcan_adapter ad;
    frame_queue *rx;          /**< board's RX queue, while input is processed */
    transport_stats *stats;   /**< counters of the owning transport */
    char out[SLCAN_LINK_OUT_CAP];
    size_t out_len;
    int rx_overflow;          /**< the RX queue refused a frame since the last F command */
    int out_overflow;         /**< output was dropped since the last F command */
    int virtual_clock;        /**< clock frames (sim_clock.h) become RX markers; the ack marker goes out */
} slcan_link;

/** Before a transport opens: with on != 0 every link created afterwards takes the host's clock frames
 *  (sim_clock.h, --clock virtual) as tick markers in the RX queue and encodes the ack marker. */
void slcan_link_virtual_clock(int on);
/** Start with a closed channel and an empty buffer; stats is the transport's counter block. */
void slcan_link_init(slcan_link *l, transport_stats *stats);
/** The host went away or a new one came: closed channel, empty buffers (counters kept). */
void slcan_link_reset(slcan_link *l);
/** Bytes from the host: commands are answered (into the output buffer), frames go into rx. */
void slcan_link_input(slcan_link *l, const char *bytes, size_t n, frame_queue *rx);
/** Take every frame from tx: encoded for the host if the channel is open, else dropped. */
void slcan_link_board_frames(slcan_link *l, frame_queue *tx, uint64_t now_us);
/** Consume n bytes from the front of the output buffer (after a successful write). */
void slcan_link_consume(slcan_link *l, size_t n);

#endif /* SLCAN_LINK_H */
