/**
 * @file linux_hal.h
 * nsm_hal.h of the Linux port: the tick talks to two frame queues that the
 * main loop moves to and from the transport between ticks; time is
 * CLOCK_MONOTONIC; health is what the transport reports.
 */
#ifndef LINUX_HAL_H
#define LINUX_HAL_H

#include <stdint.h>

#include "../common/frame_queue.h"
#include "nsm_hal.h"

/** Port-side state behind nsm_hal_* (one instance). */
typedef struct {
    frame_queue rx;              /**< transport -> tick */
    frame_queue tx;              /**< tick -> transport */
    nsm_can_health health;       /**< set by the main loop before each tick */
    uint32_t watchdog_refreshes; /**< nsm_hal_watchdog_refresh calls */
    int fault_output;            /**< last nsm_hal_fault_output level */
    uint32_t fault_output_changes; /**< level changes */
} linux_hal;

/** The port's HAL state (queues reset at start-up by linux_hal_init). */
linux_hal *linux_hal_get(void);
/** Empty queues, healthy bus, counters 0. */
void linux_hal_init(void);

#endif /* LINUX_HAL_H */
