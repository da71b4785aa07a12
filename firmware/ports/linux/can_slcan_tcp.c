/* SLCAN adapter emulation on a TCP socket bound to 127.0.0.1 (python-can: channel="socket://127.0.0.1:PORT").
 * The only file with the TCP socket OS includes. */
#define _GNU_SOURCE

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "rt.h"
#include "slcan_link.h"
#include "transport.h"

static struct {
    int listen_fd;
    int client_fd;
    unsigned port;
    slcan_link link;
} s = {.listen_fd = -1, .client_fd = -1};

static void drop_client(void)
{
    if (s.client_fd >= 0) (void)close(s.client_fd);
    s.client_fd = -1;
    slcan_link_reset(&s.link);
}

static void try_accept(transport *t)
{
    int one = 1;
    int fd = accept4(s.listen_fd, NULL, NULL, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return; /* EAGAIN: nobody waiting (other errors: try again next tick) */
    (void)setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    s.client_fd = fd;
    slcan_link_reset(&s.link);
    t->stats.host_connects++;
}

static int tcp_poll(transport *t, frame_queue *rx, uint64_t now_us)
{
    char buf[512];
    (void)now_us;
    if (s.client_fd < 0) try_accept(t);
    if (s.client_fd < 0) return 0;
    for (int i = 0; i < 64; i++) {
        ssize_t n = recv(s.client_fd, buf, sizeof buf, 0);
        if (n > 0) {
            slcan_link_input(&s.link, buf, (size_t)n, rx);
            continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return 0;
        if (n < 0 && errno == EINTR) continue;
        drop_client(); /* orderly close (0) or a reset: wait for the next client */
        return 0;
    }
    return 0;
}

static void write_out(void)
{
    while (s.client_fd >= 0 && s.link.out_len > 0u) {
        ssize_t n = send(s.client_fd, s.link.out, s.link.out_len, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (n > 0) {
            slcan_link_consume(&s.link, (size_t)n);
            continue;
        }
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;
        if (n < 0 && errno == EINTR) continue;
        drop_client();
        return;
    }
}

static int tcp_flush(transport *t, frame_queue *tx, uint64_t now_us)
{
    (void)t;
    slcan_link_board_frames(&s.link, tx, now_us);
    write_out();
    return 0;
}

static void tcp_health(transport *t, nsm_can_health *h)
{
    (void)t;
    memset(h, 0, sizeof *h);
}

static void tcp_drain(transport *t, unsigned timeout_ms)
{
    (void)t;
    for (unsigned waited = 0; waited < timeout_ms && s.link.out_len > 0u && s.client_fd >= 0; waited += 5u) {
        write_out();
        if (s.link.out_len > 0u) rt_sleep_ms(5u);
    }
}

static void tcp_close(transport *t)
{
    (void)t;
    drop_client();
    if (s.listen_fd >= 0) (void)close(s.listen_fd);
    s.listen_fd = -1;
}

int transport_slcan_tcp_open(transport *t, unsigned port, char *err, size_t errlen)
{
    struct sockaddr_in a;
    socklen_t alen = (socklen_t)sizeof a;
    int one = 1;
    memset(t, 0, sizeof *t);
    if (port > 65535u) {
        (void)snprintf(err, errlen, "TCP port %u out of range 0..65535", port);
        return -1;
    }
    s.listen_fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (s.listen_fd < 0) {
        (void)snprintf(err, errlen, "socket(AF_INET): %s", strerror(errno));
        return -1;
    }
    (void)setsockopt(s.listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK); /* loopback only, never another interface */
    if (bind(s.listen_fd, (const struct sockaddr *)&a, sizeof a) != 0 || listen(s.listen_fd, 1) != 0
        || getsockname(s.listen_fd, (struct sockaddr *)&a, &alen) != 0) {
        (void)snprintf(err, errlen, "listen on 127.0.0.1:%u: %s", port, strerror(errno));
        tcp_close(t);
        return -1;
    }
    s.port = ntohs(a.sin_port);
    s.client_fd = -1;
    slcan_link_init(&s.link, &t->stats);
    t->kind = "slcan-tcp";
    (void)snprintf(t->announce, sizeof t->announce, "SLCAN_TCP=socket://127.0.0.1:%u", s.port);
    (void)snprintf(t->describe, sizeof t->describe, "SLCAN adapter emulation on tcp 127.0.0.1:%u", s.port);
    t->poll = tcp_poll;
    t->flush = tcp_flush;
    t->health = tcp_health;
    t->drain = tcp_drain;
    t->close = tcp_close;
    return 0;
}
