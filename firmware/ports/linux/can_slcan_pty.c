/* SLCAN adapter emulation on a pseudo-terminal: the only file with the pty/termios/thread OS includes.
 *
 * The pty is served by an I/O thread of normal priority, never by the tick: on Linux a read() or
 * poll() of a pty master that finds no data in its line discipline waits for the kernel's flip-buffer
 * worker (flush_work on a normal-priority kworker), even with O_NONBLOCK. From the SCHED_FIFO tick
 * that was a priority inversion of up to 4 ms (measured) whenever the client was writing while a
 * CPU-bound process (the plant) competed for the CPUs. Now the tick only touches two lock-free frame
 * rings and an eventfd; a slow pty delays frames (which the board's freshness checks see), never a
 * tick. */
#define _GNU_SOURCE

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/eventfd.h>
#include <termios.h>
#include <unistd.h>

#include "frame_ring.h"
#include "rt.h"
#include "slcan_link.h"
#include "transport.h"

#define STATS_N 8

static struct {
    int master;
    int wake;               /* eventfd: the tick has queued frames / asks to stop */
    char slave_path[64];
    pthread_t thread;
    int thread_started;
    atomic_int stop;
    atomic_int drained;     /* I/O thread: tx ring and output buffer empty */
    frame_ring to_board;    /* I/O thread -> tick */
    frame_ring from_board;  /* tick -> I/O thread */
    _Atomic uint32_t pub[STATS_N]; /* I/O thread's transport_stats, published for the tick */
    uint32_t tick_tx_dropped; /* tick side: from_board ring full */
    /* I/O thread only: */
    int client;
    slcan_link link;
    transport_stats io;
    frame_queue io_rx, io_tx;
} s = {.master = -1, .wake = -1};

static void publish(void)
{
    const uint32_t v[STATS_N] = {s.io.rx_frames, s.io.rx_dropped, s.io.rx_ignored, s.io.tx_frames,
                                 s.io.tx_dropped, s.io.host_connects, s.io.host_commands, s.io.host_errors};
    for (int i = 0; i < STATS_N; i++) atomic_store_explicit(&s.pub[i], v[i], memory_order_relaxed);
}

/* The client went away: forget its session and discard what it left unread, so that the next
 * client does not start with stale frames. */
static void client_gone(void)
{
    int fd;
    s.client = 0;
    slcan_link_reset(&s.link);
    frame_queue_reset(&s.io_tx);
    fd = open(s.slave_path, O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (fd >= 0) {
        (void)tcflush(fd, TCIFLUSH);
        (void)close(fd);
    }
}

static void client_seen(void)
{
    if (!s.client) {
        s.client = 1;
        s.io.host_connects++;
    }
}

/* Host bytes -> SLCAN session -> io_rx -> ring. Frames the ring cannot take wait in io_rx; when io_rx
 * is full too the adapter answers BELL (its "FIFO full"). */
static void move_to_board(void)
{
    const nsm_can_frame *f;
    while ((f = frame_queue_peek(&s.io_rx)) != NULL) {
        nsm_can_frame done;
        if (frame_ring_push(&s.to_board, f) != 0) return;
        (void)frame_queue_pop(&s.io_rx, &done);
    }
}

static void read_master(void)
{
    char buf[1024];
    for (;;) {
        ssize_t n = read(s.master, buf, sizeof buf);
        if (n > 0) {
            client_seen();
            slcan_link_input(&s.link, buf, (size_t)n, &s.io_rx);
            move_to_board();
            continue;
        }
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && errno == EIO) { /* no process has the slave open */
            if (s.client) client_gone();
        }
        return; /* EAGAIN: all read */
    }
}

static void write_master(void)
{
    nsm_can_frame f;
    while (frame_ring_pop(&s.from_board, &f)) (void)frame_queue_push(&s.io_tx, &f);
    slcan_link_board_frames(&s.link, &s.io_tx, rt_now_us());
    while (s.link.out_len > 0u) {
        ssize_t n = write(s.master, s.link.out, s.link.out_len);
        if (n > 0) {
            slcan_link_consume(&s.link, (size_t)n);
            continue;
        }
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && errno == EIO) client_gone();
        return; /* EAGAIN: the client reads slowly; the rest waits */
    }
}

/* eventfd write/read: the result only matters to the kernel (the counter saturates far away). */
static void kick(void)
{
    uint64_t one = 1u;
    ssize_t w = write(s.wake, &one, sizeof one);
    (void)w;
}

static void refresh_stats(transport *t)
{
    t->stats.rx_frames = atomic_load_explicit(&s.pub[0], memory_order_relaxed);
    t->stats.rx_dropped = atomic_load_explicit(&s.pub[1], memory_order_relaxed);
    t->stats.rx_ignored = atomic_load_explicit(&s.pub[2], memory_order_relaxed);
    t->stats.tx_frames = atomic_load_explicit(&s.pub[3], memory_order_relaxed);
    t->stats.tx_dropped = atomic_load_explicit(&s.pub[4], memory_order_relaxed) + s.tick_tx_dropped;
    t->stats.host_connects = atomic_load_explicit(&s.pub[5], memory_order_relaxed);
    t->stats.host_commands = atomic_load_explicit(&s.pub[6], memory_order_relaxed);
    t->stats.host_errors = atomic_load_explicit(&s.pub[7], memory_order_relaxed);
}

static void *io_thread(void *arg)
{
    (void)arg;
    while (!atomic_load_explicit(&s.stop, memory_order_acquire)) {
        struct pollfd pfd[2];
        uint64_t ev;
        pfd[0].fd = s.master;
        pfd[0].events = (short)(POLLIN | (s.link.out_len > 0u ? POLLOUT : 0));
        pfd[0].revents = 0;
        pfd[1].fd = s.wake;
        pfd[1].events = POLLIN;
        pfd[1].revents = 0;
        /* 5 ms: also the period of the hang-up check while no client is there (POLLHUP persists). */
        if (poll(pfd, 2, s.client ? 100 : 5) < 0 && errno != EINTR) break;
        if (pfd[1].revents & POLLIN) {
            ssize_t r = read(s.wake, &ev, sizeof ev);
            (void)r;
        }
        if (pfd[0].revents & POLLIN) read_master();
        else if ((pfd[0].revents & POLLHUP) && s.client) client_gone();
        else if (!(pfd[0].revents & POLLHUP)) client_seen();
        if (!s.client && (pfd[0].revents & POLLHUP)) rt_sleep_ms(5u); /* nobody there: do not spin */
        move_to_board();
        write_master();
        atomic_store_explicit(&s.drained,
                              frame_ring_count(&s.from_board) == 0u && s.link.out_len == 0u ? 1 : 0,
                              memory_order_release);
        publish();
    }
    return NULL;
}

static int pty_poll(transport *t, frame_queue *rx, uint64_t now_us)
{
    nsm_can_frame f;
    (void)t;
    (void)now_us;
    while (frame_queue_count(rx) < rx->limit && frame_ring_pop(&s.to_board, &f)) (void)frame_queue_push(rx, &f);
    return 0;
}

static int pty_flush(transport *t, frame_queue *tx, uint64_t now_us)
{
    nsm_can_frame f;
    int any = 0;
    (void)now_us;
    while (frame_queue_pop(tx, &f)) {
        if (frame_ring_push(&s.from_board, &f) != 0) s.tick_tx_dropped++;
        else any = 1;
    }
    if (any) kick();
    refresh_stats(t);
    return 0;
}

static void pty_health(transport *t, nsm_can_health *h)
{
    (void)t;
    memset(h, 0, sizeof *h); /* an emulated bus: no error counters */
}

static void pty_drain(transport *t, unsigned timeout_ms)
{
    (void)t;
    kick();
    for (unsigned waited = 0; waited < timeout_ms; waited += 2u) {
        rt_sleep_ms(2u);
        if (atomic_load_explicit(&s.drained, memory_order_acquire) && frame_ring_count(&s.from_board) == 0u) break;
    }
}

static void pty_close(transport *t)
{
    if (s.thread_started) {
        atomic_store_explicit(&s.stop, 1, memory_order_release);
        kick();
        (void)pthread_join(s.thread, NULL);
        s.thread_started = 0;
        refresh_stats(t);
    }
    if (s.master >= 0) (void)close(s.master);
    if (s.wake >= 0) (void)close(s.wake);
    s.master = -1;
    s.wake = -1;
}

int transport_slcan_pty_open(transport *t, char *err, size_t errlen)
{
    struct termios tio;
    pthread_attr_t attr;
    int slave;
    int rc;
    memset(t, 0, sizeof *t);
    s.master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (s.master < 0) {
        (void)snprintf(err, errlen, "posix_openpt: %s", strerror(errno));
        return -1;
    }
    if (grantpt(s.master) != 0 || unlockpt(s.master) != 0 || ptsname_r(s.master, s.slave_path, sizeof s.slave_path) != 0) {
        (void)snprintf(err, errlen, "pseudo-terminal set-up: %s", strerror(errno));
        pty_close(t);
        return -1;
    }
    /* Raw mode on the line discipline (no echo, no CR/NL translation): the setting stays with the
     * pty while the master is open, whoever opens the slave later. */
    slave = open(s.slave_path, O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (slave < 0 || tcgetattr(slave, &tio) != 0) {
        (void)snprintf(err, errlen, "%s: %s", s.slave_path, strerror(errno));
        if (slave >= 0) (void)close(slave);
        pty_close(t);
        return -1;
    }
    cfmakeraw(&tio);
    (void)cfsetispeed(&tio, B115200);
    (void)cfsetospeed(&tio, B115200);
    if (tcsetattr(slave, TCSANOW, &tio) != 0) {
        (void)snprintf(err, errlen, "tcsetattr %s: %s", s.slave_path, strerror(errno));
        (void)close(slave);
        pty_close(t);
        return -1;
    }
    (void)close(slave);
    s.wake = eventfd(0u, EFD_NONBLOCK | EFD_CLOEXEC);
    if (s.wake < 0) {
        (void)snprintf(err, errlen, "eventfd: %s", strerror(errno));
        pty_close(t);
        return -1;
    }
    s.client = 0;
    memset(&s.io, 0, sizeof s.io);
    s.tick_tx_dropped = 0u;
    frame_ring_reset(&s.to_board);
    frame_ring_reset(&s.from_board);
    frame_queue_reset(&s.io_rx);
    frame_queue_reset(&s.io_tx);
    slcan_link_init(&s.link, &s.io);
    atomic_store(&s.stop, 0);
    atomic_store(&s.drained, 1);
    publish();
    /* Normal scheduling for the I/O thread even if the process later becomes SCHED_FIFO: it is
     * created before rt_realtime_setup, and explicit attributes keep it SCHED_OTHER regardless. */
    (void)pthread_attr_init(&attr);
    (void)pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
    (void)pthread_attr_setschedpolicy(&attr, SCHED_OTHER);
    rc = pthread_create(&s.thread, &attr, io_thread, NULL);
    (void)pthread_attr_destroy(&attr);
    if (rc != 0) {
        (void)snprintf(err, errlen, "pthread_create: %s", strerror(rc));
        pty_close(t);
        return -1;
    }
    s.thread_started = 1;
    t->kind = "slcan-pty";
    (void)snprintf(t->announce, sizeof t->announce, "SLCAN_PTY=%s", s.slave_path);
    (void)snprintf(t->describe, sizeof t->describe, "SLCAN adapter emulation on %s", s.slave_path);
    t->poll = pty_poll;
    t->flush = pty_flush;
    t->health = pty_health;
    t->drain = pty_drain;
    t->close = pty_close;
    return 0;
}
