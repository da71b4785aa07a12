/*
 * STUB application for the STM32F405 port's own build (see stub/nsm_app.h).
 * Behaves like the core with no drives on the bus: stays in WAIT_DRIVES,
 * commands no torque, drains received frames, sends Board_Status every
 * 10 ms and refreshes the watchdog at the end of every tick.
 */
#include "nsm_app.h"

#include <stddef.h>

#include "nsm_err.h"
#include "nsm_hal.h"

#define STUB_STATE_WAIT_DRIVES 1
#define STUB_BOARD_STATUS_ID 0x201u

void nsm_app_default_config(nsm_app_config *cfg)
{
    if (cfg != NULL) {
        cfg->status_period_ticks = 10u;
    }
}

int nsm_app_init(nsm_app *app, const nsm_app_config *cfg)
{
    if (app == NULL || cfg == NULL || cfg->status_period_ticks == 0u) {
        return NSM_ERR_ARG;
    }
    app->cfg = *cfg;
    app->ticks = 0u;
    app->overruns = 0u;
    app->rx_frames = 0u;
    app->state = STUB_STATE_WAIT_DRIVES;
    app->fault = NSM_FAULT_NONE;
    return NSM_OK;
}

void nsm_app_tick(nsm_app *app)
{
    nsm_can_frame f;
    nsm_can_health h;
    int n = 0;
    while (n < 16 && nsm_hal_can_recv(&f) == 1) {
        app->rx_frames++;
        n++;
    }
    nsm_hal_can_health(&h);
    (void)nsm_hal_time_us();
    app->ticks++;
    if (app->ticks % app->cfg.status_period_ticks == 0u) {
        nsm_can_frame s = {STUB_BOARD_STATUS_ID, 8u, {0}};
        s.data[0] = (uint8_t)app->state;
        s.data[1] = (uint8_t)app->fault;
        (void)nsm_hal_can_send(&s);
    }
    nsm_hal_fault_output(app->fault != NSM_FAULT_NONE);
    nsm_hal_watchdog_refresh();
}

void nsm_app_report_overrun(nsm_app *app) { app->overruns++; }

int nsm_app_state(const nsm_app *app) { return app->state; }

int nsm_app_fault(const nsm_app *app) { return app->fault; }
