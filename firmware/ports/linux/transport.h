/**
 * @file transport.h
 * CAN transports of the Linux port. Each lives in one adapter file that holds
 * all of its OS includes: can_socketcan.c (raw AF_CAN socket), can_slcan_pty.c
 * (SLCAN adapter emulation on a pseudo-terminal), can_slcan_tcp.c (the same on
 * a TCP socket bound to 127.0.0.1). Every call is non-blocking except
 * drain() (shut-down only). One instance of each transport per process.
 * The pty transport serves the pty from its own normal-priority I/O thread
 * and meets the tick through lock-free rings (see can_slcan_pty.c for why);
 * the other two do their non-blocking socket calls in the tick thread.
 */
#ifndef TRANSPORT_H
#define TRANSPORT_H

#include <stddef.h>
#include <stdint.h>

#include "../common/frame_queue.h"
#include "nsm_hal.h"

/** Counters of a transport. */
typedef struct {
    uint32_t rx_frames;       /**< frames put into the board's RX queue */
    uint32_t rx_dropped;      /**< frames lost: RX queue full */
    uint32_t rx_ignored;      /**< extended / remote / error frames the board does not take */
    uint32_t tx_frames;       /**< board frames delivered (socket) or forwarded to the host (SLCAN) */
    uint32_t tx_dropped;      /**< board frames lost (no client / channel closed / output full) */
    uint32_t host_connects;   /**< SLCAN: clients seen (pty opened, TCP accepted) */
    uint32_t host_commands;   /**< SLCAN: command lines from the host */
    uint32_t host_errors;     /**< SLCAN: lines answered with BELL */
} transport_stats;

typedef struct transport transport;

/** A transport: function table plus its one-line announcement. */
struct transport {
    const char *kind;        /**< "socketcan", "slcan-pty", "slcan-tcp" */
    char announce[128];      /**< line printed on stdout at start ("SLCAN_PTY=/dev/pts/3", ...), or "" */
    char describe[128];      /**< human-readable endpoint for logs */
    /** Move every frame received so far into rx. 0, or -1 on a fatal error (message in err). */
    int (*poll)(transport *t, frame_queue *rx, uint64_t now_us);
    /** Send the board's frames from tx (frames that cannot go yet stay queued for SocketCAN; SLCAN
     *  drops them when no client has the channel open). 0, or -1 on a fatal error. */
    int (*flush)(transport *t, frame_queue *tx, uint64_t now_us);
    /** CAN controller health seen by the transport. */
    void (*health)(transport *t, nsm_can_health *h);
    /** Wait up to timeout_ms for buffered output to leave (shut-down). */
    void (*drain)(transport *t, unsigned timeout_ms);
    /** Close everything. */
    void (*close)(transport *t);
    transport_stats stats;
    char err[160];           /**< message of the last fatal error */
};

/** Open "socketcan:IFACE". 0, or -1 with a message in err (e.g. no AF_CAN in the kernel). */
int transport_socketcan_open(transport *t, const char *ifname, char *err, size_t errlen);
/** Open a pseudo-terminal pair and pose as an SLCAN adapter on it. 0 or -1. */
int transport_slcan_pty_open(transport *t, char *err, size_t errlen);
/** Listen on 127.0.0.1:port (0: any free port, see announce) and pose as an SLCAN adapter to one client
 *  at a time. 0 or -1. */
int transport_slcan_tcp_open(transport *t, unsigned port, char *err, size_t errlen);

#endif /* TRANSPORT_H */
