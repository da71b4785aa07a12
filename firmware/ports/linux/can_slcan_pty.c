/* SLCAN adapter emulation on a pseudo-terminal: the only file with the pty/termios OS includes. */
#define _GNU_SOURCE

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include "rt.h"
#include "slcan_link.h"
#include "transport.h"

static struct {
    int master;
    char slave_path[64];
    int client;   /* 1 while a process has the slave open (master reads do not fail with EIO) */
    slcan_link link;
} s = {.master = -1};

/* The client went away: forget its session and discard what it left unread, so that the next
 * client does not start with stale frames. */
static void client_gone(transport *t)
{
    int fd;
    (void)t;
    s.client = 0;
    slcan_link_reset(&s.link);
    fd = open(s.slave_path, O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (fd >= 0) {
        (void)tcflush(fd, TCIFLUSH);
        (void)close(fd);
    }
}

static int pty_poll(transport *t, frame_queue *rx, uint64_t now_us)
{
    char buf[512];
    (void)now_us;
    for (int i = 0; i < 64; i++) {
        ssize_t n = read(s.master, buf, sizeof buf);
        if (n > 0) {
            if (!s.client) {
                s.client = 1;
                t->stats.host_connects++;
            }
            slcan_link_input(&s.link, buf, (size_t)n, rx);
            continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
            if (!s.client) {
                s.client = 1;
                t->stats.host_connects++;
            }
            return 0;
        }
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && errno == EIO) { /* no process has the slave open */
            if (s.client) client_gone(t);
            return 0;
        }
        (void)snprintf(t->err, sizeof t->err, "read %s master: %s", s.slave_path, n == 0 ? "EOF" : strerror(errno));
        return -1;
    }
    return 0;
}

static int write_out(transport *t)
{
    while (s.link.out_len > 0u) {
        ssize_t n = write(s.master, s.link.out, s.link.out_len);
        if (n > 0) {
            slcan_link_consume(&s.link, (size_t)n);
            continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return 0; /* the client reads slowly */
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && errno == EIO) {
            client_gone(t);
            return 0;
        }
        (void)snprintf(t->err, sizeof t->err, "write %s master: %s", s.slave_path, strerror(errno));
        return -1;
    }
    return 0;
}

static int pty_flush(transport *t, frame_queue *tx, uint64_t now_us)
{
    slcan_link_board_frames(&s.link, tx, now_us);
    return write_out(t);
}

static void pty_health(transport *t, nsm_can_health *h)
{
    (void)t;
    memset(h, 0, sizeof *h); /* an emulated bus: no error counters */
}

static void pty_drain(transport *t, unsigned timeout_ms)
{
    for (unsigned waited = 0; waited < timeout_ms && s.link.out_len > 0u && s.client; waited += 5u) {
        if (write_out(t) != 0) return;
        if (s.link.out_len > 0u) rt_sleep_ms(5u);
    }
}

static void pty_close(transport *t)
{
    (void)t;
    if (s.master >= 0) (void)close(s.master);
    s.master = -1;
}

int transport_slcan_pty_open(transport *t, char *err, size_t errlen)
{
    struct termios tio;
    int slave;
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
    s.client = 0;
    slcan_link_init(&s.link, &t->stats);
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
