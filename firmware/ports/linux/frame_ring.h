/**
 * @file frame_ring.h
 * Lock-free single-producer/single-consumer ring of CAN frames between the
 * real-time tick thread and a transport's I/O thread (C11 atomics, no locks,
 * no syscalls: neither side ever waits for the other).
 */
#ifndef FRAME_RING_H
#define FRAME_RING_H

#include <stdatomic.h>
#include <stdint.h>

#include "nsm_hal.h"

/** Capacity, frames (a power of two). */
#define FRAME_RING_CAP 1024u
_Static_assert((FRAME_RING_CAP & (FRAME_RING_CAP - 1u)) == 0u, "FRAME_RING_CAP must be a power of two");

/** The ring: head written only by the producer, tail only by the consumer; indices run freely. */
typedef struct {
    nsm_can_frame f[FRAME_RING_CAP];
    _Atomic uint32_t head;
    _Atomic uint32_t tail;
} frame_ring;

/** Empty the ring (only while neither side uses it). */
static inline void frame_ring_reset(frame_ring *r)
{
    atomic_store_explicit(&r->head, 0u, memory_order_relaxed);
    atomic_store_explicit(&r->tail, 0u, memory_order_relaxed);
}
/** Producer: append *f; 0, or -1 if full. */
static inline int frame_ring_push(frame_ring *r, const nsm_can_frame *f)
{
    uint32_t h = atomic_load_explicit(&r->head, memory_order_relaxed);
    uint32_t t = atomic_load_explicit(&r->tail, memory_order_acquire);
    if ((uint32_t)(h - t) >= FRAME_RING_CAP) return -1;
    r->f[h & (FRAME_RING_CAP - 1u)] = *f;
    atomic_store_explicit(&r->head, h + 1u, memory_order_release);
    return 0;
}
/** Consumer: take the oldest frame into *f; 1, or 0 if empty. */
static inline int frame_ring_pop(frame_ring *r, nsm_can_frame *f)
{
    uint32_t t = atomic_load_explicit(&r->tail, memory_order_relaxed);
    uint32_t h = atomic_load_explicit(&r->head, memory_order_acquire);
    if (h == t) return 0;
    *f = r->f[t & (FRAME_RING_CAP - 1u)];
    atomic_store_explicit(&r->tail, t + 1u, memory_order_release);
    return 1;
}
/** Either side: frames in the ring (a snapshot). */
static inline uint32_t frame_ring_count(frame_ring *r)
{
    return atomic_load_explicit(&r->head, memory_order_acquire) - atomic_load_explicit(&r->tail, memory_order_acquire);
}

#endif /* FRAME_RING_H */
