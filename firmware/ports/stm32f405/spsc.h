/**
 * @file spsc.h
 * Index half of a lock-free single-producer/single-consumer ring (the
 * caller owns the element array, whose size is a power of two). One side
 * runs in an interrupt, the other in a lower-priority context; neither ever
 * waits. The indices run freely (wrap at 2^32) and are masked on use, so
 * head - tail is the fill level and all slots are usable.
 *
 * Ordering: the producer writes the element, then a barrier, then publishes
 * head; the consumer reads head, a barrier, the element, a barrier, then
 * publishes tail. On a single Cortex-M core the DMB is stronger than needed
 * (program order is kept for normal memory) but it is also the compiler
 * barrier that stops element accesses from moving across the index update.
 */
#ifndef SPSC_H
#define SPSC_H

#include <stdint.h>

#if defined(__arm__)
#define BOARD_SPSC_BARRIER() __asm__ volatile("dmb" ::: "memory")
#else
#define BOARD_SPSC_BARRIER() __atomic_thread_fence(__ATOMIC_SEQ_CST)
#endif

/** Ring indices: head written only by the producer, tail only by the consumer. */
typedef struct {
    volatile uint32_t head;
    volatile uint32_t tail;
} board_spsc;

/** Producer: 1 if a slot is free. */
static inline int board_spsc_can_push(const board_spsc *r, uint32_t size)
{
    return (uint32_t)(r->head - r->tail) < size;
}
/** Producer: index of the slot to fill (only after board_spsc_can_push). */
static inline uint32_t board_spsc_head_index(const board_spsc *r, uint32_t size)
{
    return r->head & (size - 1u);
}
/** Producer: publish the filled slot. */
static inline void board_spsc_push_commit(board_spsc *r)
{
    uint32_t h = r->head;
    BOARD_SPSC_BARRIER();
    r->head = h + 1u;
}
/** Consumer: 1 if an element is available (then its slot may be read). */
static inline int board_spsc_can_pop(const board_spsc *r)
{
    int any = r->tail != r->head;
    BOARD_SPSC_BARRIER();
    return any;
}
/** Consumer: index of the oldest element (only after board_spsc_can_pop). */
static inline uint32_t board_spsc_tail_index(const board_spsc *r, uint32_t size)
{
    return r->tail & (size - 1u);
}
/** Consumer: release the slot just read. */
static inline void board_spsc_pop_commit(board_spsc *r)
{
    uint32_t t = r->tail;
    BOARD_SPSC_BARRIER();
    r->tail = t + 1u;
}
/** Either side: number of queued elements (a snapshot). */
static inline uint32_t board_spsc_count(const board_spsc *r)
{
    return (uint32_t)(r->head - r->tail);
}

#endif /* SPSC_H */
