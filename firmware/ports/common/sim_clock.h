/**
 * @file sim_clock.h
 * Virtual time for a host build of the board (nsm_linux --clock virtual): the
 * harness, not a timer, says when a tick happens. Over an SLCAN link the host
 * sends one extended (29-bit) clock frame per tick after the frames of that
 * millisecond; the board takes every frame received before it, runs one
 * nsm_app_tick, sends that tick's frames and then one extended ack frame
 * whose data is the tick count (uint32, little-endian). The ack is the
 * harness's barrier: everything before it belongs to the tick.
 *
 * Both ids are 29-bit, so they cannot collide with the 11-bit ODrive CAN
 * Simple ids of the drives or the board; the board's own protocol ignores
 * extended frames, and only a port started with --clock virtual reads them.
 * Never on a real bus: there the 1 kHz timer is the clock.
 */
#ifndef SIM_CLOCK_H
#define SIM_CLOCK_H

#include <stdint.h>

/** Host -> board, extended id, DLC 0: run one tick on the frames received so far. */
#define NSM_SIM_CLOCK_ID 0x1F5C10C0u
/** Board -> host, extended id, DLC 4: the tick (count since start, uint32 LE) is done. */
#define NSM_SIM_CLOCK_ACK_ID 0x1F5C10C1u

/** In-process marker in a frame queue for a received clock frame (not a CAN id: above 29 bits). */
#define NSM_SIM_CLOCK_MARK 0xFFFFFFFFu
/** In-process marker in the TX queue for the ack (encoded as NSM_SIM_CLOCK_ACK_ID by the link). */
#define NSM_SIM_CLOCK_ACK_MARK 0xFFFFFFFEu

#endif /* SIM_CLOCK_H */
