/**
 * @file frame_queue.h
 * Fixed-capacity FIFO of CAN frames for the host ports (SIL RX/TX queues,
 * Linux port queues between the transport and the tick). Single-threaded:
 * both host ports run the transport and the tick in one thread. No heap.
 */
#ifndef FRAME_QUEUE_H
#define FRAME_QUEUE_H

#include <stdint.h>

#include "nsm_hal.h"

/** Capacity of every frame queue, frames (a power of two). */
#define FRAME_QUEUE_CAP 1024u
_Static_assert((FRAME_QUEUE_CAP & (FRAME_QUEUE_CAP - 1u)) == 0u, "FRAME_QUEUE_CAP must be a power of two");

/** A FIFO of frames; indices run freely and are masked on use. */
typedef struct {
    nsm_can_frame f[FRAME_QUEUE_CAP];
    uint32_t head;   /**< next slot to write */
    uint32_t tail;   /**< oldest frame */
    uint32_t limit;  /**< usable capacity (1..FRAME_QUEUE_CAP), for fault injection of a small mailbox */
    uint32_t refused; /**< pushes refused because the queue was full */
} frame_queue;

/** Empty the queue; capacity FRAME_QUEUE_CAP, refused count 0. */
static inline void frame_queue_reset(frame_queue *q)
{
    q->head = 0u;
    q->tail = 0u;
    q->limit = FRAME_QUEUE_CAP;
    q->refused = 0u;
}
/** Frames waiting. */
static inline uint32_t frame_queue_count(const frame_queue *q) { return q->head - q->tail; }
/** Append a copy of *f: 0, or -1 if the queue is full (counted in refused). */
static inline int frame_queue_push(frame_queue *q, const nsm_can_frame *f)
{
    if (frame_queue_count(q) >= q->limit) {
        q->refused++;
        return -1;
    }
    q->f[q->head & (FRAME_QUEUE_CAP - 1u)] = *f;
    q->head++;
    return 0;
}
/** Remove the oldest frame into *f: 1, or 0 if empty. */
static inline int frame_queue_pop(frame_queue *q, nsm_can_frame *f)
{
    if (q->head == q->tail) return 0;
    *f = q->f[q->tail & (FRAME_QUEUE_CAP - 1u)];
    q->tail++;
    return 1;
}
/** Oldest frame without removing it, or NULL if empty. */
static inline const nsm_can_frame *frame_queue_peek(const frame_queue *q)
{
    return q->head == q->tail ? (const nsm_can_frame *)0 : &q->f[q->tail & (FRAME_QUEUE_CAP - 1u)];
}

#endif /* FRAME_QUEUE_H */
