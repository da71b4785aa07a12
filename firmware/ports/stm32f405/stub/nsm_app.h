/**
 * @file nsm_app.h (STUB of the STM32F405 port's own build)
 * Stand-in for firmware/core/nsm_app.h until the core's application exists.
 * port.mk puts this directory on the include path only while
 * firmware/core/nsm_app.h is missing; it is never part of the core.
 */
#ifndef NSM_APP_H
#define NSM_APP_H

#include <stdint.h>

/** Application configuration (stub: nothing to configure). */
typedef struct {
    uint32_t status_period_ticks; /**< Board_Status period, ticks */
} nsm_app_config;

/** Application state (stub). */
typedef struct {
    nsm_app_config cfg;
    uint32_t ticks;
    uint32_t overruns;
    uint32_t rx_frames;
    int state; /**< Ctrl_State value of the DBC: 1 = WAIT_DRIVES */
    int fault; /**< nsm_fault */
} nsm_app;

void nsm_app_default_config(nsm_app_config *cfg);
int nsm_app_init(nsm_app *app, const nsm_app_config *cfg);
void nsm_app_tick(nsm_app *app);
void nsm_app_report_overrun(nsm_app *app);
int nsm_app_state(const nsm_app *app);
int nsm_app_fault(const nsm_app *app);

#endif /* NSM_APP_H */
