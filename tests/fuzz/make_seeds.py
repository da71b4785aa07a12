#!/usr/bin/env python3
"""Write the seed corpora of the fuzz harnesses (tests/fuzz/corpus/<harness>/).

The seeds are committed; this script documents what each one is and rewrites
them (run from the repository root: python3 tests/fuzz/make_seeds.py). Input
formats: tests/fuzz/fuzz_proto.c and tests/fuzz/fuzz_app.c, docs/quality.md.
"""

import base64
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))


def f32(x):
    return struct.pack("<f", x)


def u32(x):
    return struct.pack("<I", x)


def write(harness, name, data):
    d = os.path.join(HERE, "corpus", harness)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as fh:
        fh.write(bytes(data))


# ---- fuzz_proto: [mode][id][dlc?][8 payload bytes][classify id u32][axis][cmd][encoder values]
# mode bits 0-1: 0 raw 32-bit id, 1 11-bit id, 2 node/cmd byte, 3 board id; bit 2: explicit dlc; bit 3: NULL checks.
def proto(name, mode, idbytes, payload, dlc=None, tail=b""):
    data = bytes([mode]) + idbytes + (bytes([dlc]) if dlc is not None else b"") + payload
    write("fuzz_proto", name, data + tail)


proto("heartbeat_axis1", 0x01, struct.pack("<H", 0x021), u32(0) + bytes([8, 0, 1, 0]))
proto("encoder_axis2", 0x01, struct.pack("<H", 0x049), f32(0.5) + f32(-1.25))
proto(
    "torque_axis1",
    0x01,
    struct.pack("<H", 0x02E),
    f32(12.5) + b"\0\0\0\0",
    tail=u32(0) + b"\x01\x0e" + b"\x01" + f32(3.0) + u32(8),
)
proto("axis_state_closed_loop", 0x01, struct.pack("<H", 0x047), u32(8) + b"\0\0\0\0")
proto("controller_mode", 0x01, struct.pack("<H", 0x02B), u32(1) + u32(1))
proto("clear_errors", 0x05, struct.pack("<H", 0x058), b"\x00" + b"\0" * 7, dlc=1)
proto("status", 0x03, b"\x00", bytes([4, 0, 0x30, 0, 0x10, 0x27, 0, 0]))
proto("telemetry", 0x0B, b"\x01", struct.pack("<hhhh", 100, -100, 5, -5))
proto("raw_wrong_dlc", 0x04, u32(0x029), b"\x09" + f32(float("nan")) + f32(1.0), dlc=None)

# ---- fuzz_app: [c0][c1][c2][wild gains if c1 bit 7] then tick records
# c0: bits 0-1 approach {1,5,20,2000} ms, bits 2-3 hold {0,1,10,500} ms, bits 4-5 path (0 circle forever,
#     1 one 20 ms lap, 2 two 5 ms laps, 3 20 ms laps forever), bit 6 feedback_hold_ticks 0, bit 7 invalid config.
# c1: bits 0-1 law, bit 2 keep weights, bit 3 heartbeat timeout 5, bit 4 enable timeout 20,
#     bit 5 status/telemetry every tick, bit 6 toy plant, bit 7 wild gains (12 more bytes: kd, alpha, ki, tau_max
#     of joint 1 then 2, gamma, lambda, l1h, l2h; a gain byte scales by 2^((b & 15) - 8), x16 in the exponent
#     if b & 0x80).
# c2: bits 0-2 tx_frames_per_tick {3, 2, 4, 8, 1 (invalid), 0 (invalid), 3, 3}.
# record: [op][reps if op bit 7][tx room if op bit 5][frames if op bit 3][event if op bit 4]
# op bits: 0 heartbeats, 1 encoder 1, 2 encoder 2, 3 extra frames, 4 event, 5 tx room, 6 double samples, 7 repeat.
NOMINAL = 0x07


def run(ticks):
    out = b""
    while ticks > 0:
        n = min(ticks, 64)
        out += bytes([0x80 | NOMINAL, n - 1])
        ticks -= n
    return out


def event(ev, args=b""):
    return bytes([0x10 | NOMINAL]) + bytes([ev]) + args


write("fuzz_app", "track_to_stopped", b"\x14\x40\x00" + run(120))
write("fuzz_app", "estop_then_clear", b"\x04\x00\x00" + run(30) + event(0) + run(8) + event(1) + run(40))
write(
    "fuzz_app",
    "nan_position",
    b"\x00\x00\x00" + run(20) + bytes([0x08 | NOMINAL, 0x00, 0x0B]) + u32(0x7FC00000) + run(4),
)
write("fuzz_app", "config_invalid", b"\x80\x00\x00" + run(6) + event(1) + run(4))
write("fuzz_app", "tx_refused", b"\x04\x00\x00" + run(25) + bytes([0xA0 | NOMINAL, 11, 0x00]) + run(10))
write(
    "fuzz_app",
    "bus_off",
    b"\x05\x00\x01" + run(25) + event(3, b"\x01\x10\x20") + run(3) + event(4) + event(1) + run(30),
)
write(
    "fuzz_app",
    "drive_error",
    b"\x04\x08\x02" + run(25) + event(5, u32(0x800)) + run(5) + event(12) + event(1) + run(30),
)
# ADAPTIVE law, toy plant, joint-2 kd ~ 1e34 and alpha ~ 3e35 (float): the controller's torque becomes NaN in
# APPROACH -> NONFINITE_OUTPUT, nothing sent.
write(
    "fuzz_app",
    "huge_gains_nan_torque",
    bytes.fromhex(
        "41d11300874605ffff3374404109090909090909090909090909090909090909090909090909090909090909090969090909090909090909090909090909090909"
        "0909090909090909090909090909090909090909090909098909090949090909d1d10d2e0000050700070004ffffff0400010171747171e9b33004c30187059100d1"
    ),
)  # found by the fuzzer
write(
    "fuzz_app",
    "wild_gains",
    b"\x01\x80\x00" + bytes([12, 4, 8, 9, 3, 8, 15, 8, 0x40, 0xC0, 0x80, 0x60]) + run(40),
)
# Found by `make fuzz-long` (this session's firmware): a sample far behind the one in use and beyond
# the joint limit was dropped as a late frame while the previous torque was held; now a sample further
# behind than a late one can be is BAD_MEASUREMENT, and a late one beyond the limit is JOINT_LIMIT.
write(
    "fuzz_app",
    "regress_late_sample_beyond_joint_limit",
    base64.b64decode(
        "QdETAIdGBf//MXSRAIAAr6+vr6+vr6+vr6+vr6+vr6+vrwtQUFCvr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+"
        "vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr6+vr68AoWfE+IcY0Q=="
    ),
)


# ---- fuzz_slcan: [c0][c1][c2][c3] then the host's byte stream (SLCAN text).
# c0 bits 0-2 adapter chunking, 3-5 link chunking {1, 2, 3, 7, 16, 41, whole, random 1..64}, bit 6 no status
#    callback, bit 7 NULL-argument checks; c1 bits 0-2 RX queue limit {1, 2, 3, 5, 8, 64, 1024, 1024}, bits 3-4
#    output consumed {never, all, random part, random part 1 chunk in 4}, bits 5-6 board frames per chunk
#    {0, 1, 0..3, 0..15}, bit 7 board pops RX frames; c2 PRNG seed; c3 status flags of the bare adapter.
def slcan(name, c0, c1, c2, c3, text):
    write("fuzz_slcan", name, bytes([c0, c1, c2, c3]) + text)


# python-can's slcanBus(bitrate=1000000) start (C, S8, "", O), frames of each kind, queries, shutdown.
slcan(
    "python_can_session",
    0x36,
    0xAE,
    0x01,
    0x81,
    b"C\rS8\r\rO\rt1230811223344556677\rT1234567880011223344556677\rr1230\rR123456780\rV\rv\rN\rF\rC\r",
)
# Time stamps on (Z1), bit-rate register, filters, listen-only; board frames with stamps; CRLF line ends.
slcan(
    "timestamps_listen_only",
    0x0F,
    0xD6,
    0x02,
    0x00,
    b"Z1\r\ns031C\r\nM00000000\rmFFFFFFFF\rL\rt0212AABB\rF\rC\rZ0\rO\rt0212aabb\rC\r",
)
# Frame lines the host may decode (adapter -> host, with a stamp) and edge ids / DLCs.
slcan(
    "frame_lines_stamped",
    0xC7,
    0x07,
    0x03,
    0x00,
    b"t12380011223344556677EA5F\rt7FF0\rT1FFFFFFF0\rt00010000\rT000000211CC0123\rr7FF8\rR1FFFFFFF81234\r",
)
# Malformed frames and commands: id out of range, DLC 9, bad hex, short, overlong, FD frames, unknown letters.
slcan(
    "malformed",
    0x00,
    0x07,
    0x04,
    0x00,
    b"O\rt8000\rT200000000\rt1239\rt12G100\rt12\rt1231F\rt12311\r"
    + b"t" * 45
    + b"\rd0010\rY2\rQ\rOx\r\a\rS\rSA\rs12\rZ2\r",
)
# RX queue of one frame, the board never pops: RX_FIFO_FULL in F, then cleared.
slcan("rx_queue_full", 0x31, 0x00, 0x05, 0x00, b"O\rt0010\rt0020\rt0030\rF\rF\rt0040\rC\rF\r")
# Board traffic (0..15 frames per chunk) never read by the host: output overflow, DATA_OVERRUN in F.
slcan("output_overflow", 0x00, 0x60, 0x06, 0x00, b"Z1\rO\r" + b"V\r" * 200 + b"F\rF\rC\r")
