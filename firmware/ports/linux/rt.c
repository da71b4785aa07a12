/* Real-time services of the Linux port: the only file with timer, scheduler and signal OS includes. */
#define _GNU_SOURCE

#include "rt.h"

#include <errno.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

static int s_tfd = -1;

uint64_t rt_now_ns(void)
{
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

uint64_t rt_now_us(void) { return rt_now_ns() / 1000u; }

void rt_realtime_setup(int lock_memory, int prio, rt_setup_result *res)
{
    memset(res, 0, sizeof *res);
    res->prio = prio;
    if (lock_memory) {
        if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) res->mlock_ok = 1;
        else (void)snprintf(res->mlock_msg, sizeof res->mlock_msg, "mlockall: %s", strerror(errno));
    } else {
        (void)snprintf(res->mlock_msg, sizeof res->mlock_msg, "not requested (--no-mlock)");
    }
    if (prio > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = prio;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0) res->fifo_ok = 1;
        else (void)snprintf(res->fifo_msg, sizeof res->fifo_msg, "sched_setscheduler(SCHED_FIFO, %d): %s", prio,
                            strerror(errno));
    } else {
        (void)snprintf(res->fifo_msg, sizeof res->fifo_msg, "not requested (--prio 0)");
    }
}

int rt_timer_start(uint64_t period_ns, uint64_t *first_ns, char *err, size_t errlen)
{
    struct itimerspec its;
    uint64_t first;
    s_tfd = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC);
    if (s_tfd < 0) {
        (void)snprintf(err, errlen, "timerfd_create: %s", strerror(errno));
        return -1;
    }
    first = rt_now_ns() + period_ns;
    memset(&its, 0, sizeof its);
    its.it_value.tv_sec = (time_t)(first / 1000000000u);
    its.it_value.tv_nsec = (long)(first % 1000000000u);
    its.it_interval.tv_sec = (time_t)(period_ns / 1000000000u);
    its.it_interval.tv_nsec = (long)(period_ns % 1000000000u);
    if (timerfd_settime(s_tfd, TFD_TIMER_ABSTIME, &its, NULL) != 0) {
        (void)snprintf(err, errlen, "timerfd_settime: %s", strerror(errno));
        (void)close(s_tfd);
        s_tfd = -1;
        return -1;
    }
    *first_ns = first;
    return 0;
}

int64_t rt_timer_wait(void)
{
    uint64_t n = 0;
    ssize_t r = read(s_tfd, &n, sizeof n);
    if (r == (ssize_t)sizeof n) return (int64_t)n;
    if (r < 0 && errno == EINTR) return 0;
    return -1;
}

void rt_timer_stop(void)
{
    if (s_tfd >= 0) (void)close(s_tfd);
    s_tfd = -1;
}

int rt_install_signals(void (*handler)(int signo))
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = handler;
    (void)sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: the timer read returns EINTR at once */
    if (sigaction(SIGINT, &sa, NULL) != 0 || sigaction(SIGTERM, &sa, NULL) != 0) return -1;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = SIG_IGN;
    (void)sigemptyset(&sa.sa_mask);
    return sigaction(SIGPIPE, &sa, NULL);
}

void rt_sleep_ms(unsigned ms)
{
    struct timespec ts;
    ts.tv_sec = (time_t)(ms / 1000u);
    ts.tv_nsec = (long)(ms % 1000u) * 1000000L;
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

void rt_sleep_us(unsigned us)
{
    struct timespec ts;
    ts.tv_sec = (time_t)(us / 1000000u);
    ts.tv_nsec = (long)(us % 1000000u) * 1000L;
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}
