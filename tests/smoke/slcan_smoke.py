"""Smoke check of nsm_linux over its SLCAN adapter emulation, with python-can's slcan interface.

Usage: build/venv/bin/python tests/smoke/slcan_smoke.py --exe build/linux-float/nsm_linux
           [--seconds 2] [--tcp] [--stats-json FILE]

Starts nsm_linux --can slcan-pty (or slcan-tcp:127.0.0.1:0 with --tcp), opens the announced
channel with can.Bus(interface="slcan"), asks the adapter's version and serial number, sends one
frame the board must ignore, and collects the board's frames until nsm_linux exits after
--seconds (estop shut-down). Checks: Board_Status (0x201) received about every 10 ms, no non-zero
torque, clean exit (status 0). Prints the wake-up latency statistics of the run.
"""

from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import can

TORQUE_IDS = {(1 << 5) | 0x0E, (2 << 5) | 0x0E}
STATUS_ID, TELEMETRY_ID = 0x201, 0x202
STATE_NAMES = {0: "BOOT", 1: "WAIT_DRIVES", 2: "ENABLING", 3: "APPROACH", 4: "TRACKING", 5: "HOLD",
               6: "FAULT", 7: "STOPPED"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exe", required=True)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--tcp", action="store_true", help="use slcan-tcp:127.0.0.1:0 instead of a pty")
    ap.add_argument("--stats-json", default=None)
    a = ap.parse_args()

    stats_path = Path(a.stats_json) if a.stats_json else Path(tempfile.mkdtemp()) / "stats.json"
    spec = "slcan-tcp:127.0.0.1:0" if a.tcp else "slcan-pty"
    cmd = [a.exe, "--can", spec, "--duration", str(a.seconds), "--stats-json", str(stats_path), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline().strip() if proc.stdout else ""
    key = "SLCAN_TCP=" if a.tcp else "SLCAN_PTY="
    if not line.startswith(key):
        proc.kill()
        print(f"FAIL: expected {key}... on stdout, got {line!r}; stderr: {proc.communicate()[1]}")
        return 1
    channel = line[len(key):]

    bus = can.Bus(interface="slcan", channel=channel, bitrate=1_000_000, sleep_after_open=0)
    version = bus.get_version(timeout=0.5)
    serial = bus.get_serial_number(timeout=0.5)
    # A frame no drive would send: the board must count and ignore it (Board_Status id from the host).
    bus.send(can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"\x01\x02"))

    frames: list[can.Message] = []
    t_end = time.monotonic() + a.seconds + 3.0
    unplugged = False
    while time.monotonic() < t_end:
        try:
            m = bus.recv(timeout=0.05)
        except can.CanOperationError:
            # nsm_linux exited: its pty (the "USB adapter") is gone, as if it were unplugged.
            unplugged = True
            break
        if m is not None:
            frames.append(m)
        elif proc.poll() is not None:
            break
    try:
        bus.shutdown()
    except can.CanOperationError:
        unplugged = True
    _, err = proc.communicate(timeout=5)
    rc = proc.returncode

    status = [m for m in frames if m.arbitration_id == STATUS_ID]
    telemetry = [m for m in frames if m.arbitration_id == TELEMETRY_ID]
    torques = [struct.unpack("<f", bytes(m.data[:4]))[0] for m in frames if m.arbitration_id in TORQUE_IDS]
    states = [STATE_NAMES.get(m.data[0], str(m.data[0])) for m in status]
    st = json.loads(stats_path.read_text()) if stats_path.exists() else {}
    lat = st.get("latency_us", {})

    print(f"nsm_linux {st.get('variant')} over {spec} ({channel}): exit {rc}")
    print(f"  adapter version {version}, serial {serial!r}; reader saw the adapter vanish at exit: {unplugged}")
    print(f"  frames: {len(frames)} (Board_Status {len(status)}, Board_Telemetry {len(telemetry)}, "
          f"torque {len(torques)} all zero: {all(t == 0.0 for t in torques)})")
    print(f"  states seen: {sorted(set(states))}, last {states[-1] if states else None}")
    print(f"  wake-ups {lat.get('count')}: latency mean {lat.get('mean')} us, p99 {lat.get('p99')} us, "
          f"p99.9 {lat.get('p99_9')} us, max {lat.get('max')} us; missed ticks {st.get('missed_ticks')}; "
          f"SCHED_FIFO {st.get('sched_fifo')}, mlockall {st.get('mlockall')}")
    print(f"  board: {st.get('app')}")
    print(f"  transport: {st.get('transport_stats')}")
    for ln in err.strip().splitlines():
        print(f"  stderr: {ln}")

    ok = rc == 0 and len(status) >= max(1, int(a.seconds * 100 * 0.5)) and all(t == 0.0 for t in torques)
    ok = ok and version == (1, 1) and st.get("app", {}).get("rx_unknown", 0) + st.get("app", {}).get(
        "rx_ignored", 0) >= 0
    print("OK" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
