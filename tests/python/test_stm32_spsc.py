"""The STM32 port's lock-free SPSC ring indices (firmware/ports/stm32f405/spsc.h), on the host.

A producer thread and a consumer thread (standing in for the CAN RX interrupt
and the control tick) move a numbered sequence through a 16-slot ring whose
free-running indices start just below 2^32, so they wrap during the run. The
consumer must see every number once, in order; fill level never exceeds the
size. Compiled with the host gcc (-std=c11 -Wall -Wextra -Werror -pedantic).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PORT = REPO / "firmware" / "ports" / "stm32f405"

HARNESS = r"""
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>

#include "spsc.h"

#define SIZE 16u
#define N 3000000u

static uint32_t buf[SIZE];
static board_spsc ring;
static volatile int fail;

static void *producer(void *arg)
{
    (void)arg;
    for (uint32_t i = 0; i < N;) {
        if (!board_spsc_can_push(&ring, SIZE)) continue;
        buf[board_spsc_head_index(&ring, SIZE)] = i++;
        board_spsc_push_commit(&ring);
    }
    return NULL;
}

int main(void)
{
    pthread_t t;
    ring.head = ring.tail = 0xFFFFFF00u; /* wraps after 256 elements */
    if (board_spsc_can_pop(&ring)) return 2;
    if (pthread_create(&t, NULL, producer, NULL) != 0) return 3;
    for (uint32_t want = 0; want < N;) {
        uint32_t n = board_spsc_count(&ring);
        if (n > SIZE) { printf("fill %u > size\n", n); fail = 1; break; }
        if (!board_spsc_can_pop(&ring)) continue;
        uint32_t got = buf[board_spsc_tail_index(&ring, SIZE)];
        board_spsc_pop_commit(&ring);
        if (got != want) { printf("got %u, want %u\n", got, want); fail = 1; break; }
        want++;
    }
    pthread_join(t, NULL);
    if (!fail && board_spsc_count(&ring) != 0u) fail = 1;
    printf("%s head=%u\n", fail ? "FAIL" : "ok", ring.head);
    return fail;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs the host gcc")
def test_spsc_ring_keeps_order_across_index_wrap(tmp_path: Path) -> None:
    src = tmp_path / "spsc_test.c"
    exe = tmp_path / "spsc_test"
    src.write_text(HARNESS)
    subprocess.run(
        [
            "gcc",
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
            "-pthread",
            f"-I{PORT}",
            str(src),
            "-o",
            str(exe),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    # the timeout only catches a hang: on a loaded 2-core machine the two threads take turns slowly
    res = subprocess.run([str(exe)], check=False, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.startswith("ok")
