"""CAN traces of SIL runs: candump ``.log`` files written and read with python-can.

Written with :class:`can.CanutilsLogWriter` (``candump -L`` format, one line
per frame ``(seconds) can0 ID#DATA R|T``) with *simulated* timestamps:
frames of the drives carry the plant time at which they were sent, frames of
the board the time of the tick that sent them; within one timestamp the file
order is the bus order. ``R`` marks frames the board received (the drives'),
``T`` frames the board sent. python-can (:class:`can.LogReader`), ``cantools
plot``, ``canplayer`` and ``can.logconvert`` read it.

:func:`read_trace` turns a trace back into arrays (joint angles and
velocities from the encoder frames, commanded torques, Board_Telemetry
decoded with the DBC) for :mod:`host.metrics` and the plots.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np
import numpy.typing as npt

from sim import protocol as P

FloatArray = npt.NDArray[np.float64]

#: Channel name written into the trace (fixed, so traces of two runs are byte-identical).
TRACE_CHANNEL = "can0"


class TraceWriter:
    """Buffer frames and write them in chunks through :class:`can.CanutilsLogWriter`.

    ``add(msg)`` keeps a reference (the caller must not reuse the object);
    the timestamp and channel must already be set. ``dlcs`` collects every
    frame's data length for the bus-load metric.
    """

    def __init__(self, path: Path | None, chunk: int = 20000) -> None:
        self.path = path
        self._writer = can.CanutilsLogWriter(str(path), channel=TRACE_CHANNEL) if path is not None else None
        self._buf: list[can.Message] = []
        self._chunk = chunk
        self.count = 0

    def flush(self) -> None:
        if self._writer is not None:
            w = self._writer.on_message_received
            for m in self._buf:
                w(m)
        self.count += len(self._buf)
        self._buf.clear()

    def close(self) -> None:
        self.flush()
        if self._writer is not None:
            self._writer.stop()
            self._writer = None


@dataclass
class TraceData:
    """Arrays decoded from a trace. Times in s (the trace's timestamps)."""

    #: per axis (index 0 = joint 1): encoder frames' times, Pos_Estimate in rad, Vel_Estimate in rad/s
    enc_t_s: list[FloatArray]
    enc_q_rad: list[FloatArray]
    enc_qd_rad_s: list[FloatArray]
    #: per axis: Set_Input_Torque frames' times and values
    torque_t_s: list[FloatArray]
    torque_Nm: list[FloatArray]
    #: Board_Telemetry: time, S_x (n, 2) m/s, the controller's Delta X (n, 2) m
    telem_t_s: FloatArray
    sx_m_s: FloatArray
    err_m: FloatArray
    #: Board_Status: time, Ctrl_State, Fault_Code, Tick_Overruns
    status_t_s: FloatArray
    status_state: npt.NDArray[np.int64]
    status_fault: npt.NDArray[np.int64]
    status_overruns: npt.NDArray[np.int64]
    #: every frame's timestamp and data length (bus load)
    all_t_s: FloatArray
    all_dlc: npt.NDArray[np.int64]

    def joint_samples(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Encoder samples of both joints on common timestamps: ``(t, q (n, 2), qd (n, 2))``."""
        t1, t2 = self.enc_t_s
        common, i1, i2 = np.intersect1d(np.round(t1, 6), np.round(t2, 6), return_indices=True)
        q = np.column_stack((self.enc_q_rad[0][i1], self.enc_q_rad[1][i2]))
        qd = np.column_stack((self.enc_qd_rad_s[0][i1], self.enc_qd_rad_s[1][i2]))
        return common, q, qd


def read_messages(path: Path | str) -> list[can.Message]:
    """All frames of a trace (any format python-can's LogReader knows)."""
    return list(can.LogReader(str(path)))


def decode_frames(msgs: Iterable[can.Message]) -> TraceData:
    """Decode the protocol frames of a trace (cantools for the board's frames, the DBC-checked
    struct layouts of :mod:`sim.protocol` for the per-millisecond drive frames)."""
    import struct

    db = P.load_db()
    telem = db.get_message_by_frame_id(P.BOARD_TELEMETRY_ID)
    status = db.get_message_by_frame_id(P.BOARD_STATUS_ID)
    cmds = P.cmd_ids()
    enc_cmd, torque_cmd = cmds["Get_Encoder_Estimates"], cmds["Set_Input_Torque"]
    enc = struct.Struct(P.FAST_CODECS["Get_Encoder_Estimates"].fmt)
    trq = struct.Struct(P.FAST_CODECS["Set_Input_Torque"].fmt)
    et: list[list[float]] = [[], []]
    eq: list[list[float]] = [[], []]
    ev: list[list[float]] = [[], []]
    tt: list[list[float]] = [[], []]
    tv: list[list[float]] = [[], []]
    tm_t: list[float] = []
    tm: list[tuple[float, float, float, float]] = []
    st_t: list[float] = []
    st: list[tuple[int, int, int]] = []
    all_t: list[float] = []
    all_dlc: list[int] = []
    two_pi = 2.0 * math.pi
    for m in msgs:
        if m.is_error_frame:
            continue
        all_t.append(m.timestamp)
        all_dlc.append(m.dlc)
        fid = m.arbitration_id
        if m.is_remote_frame or m.is_extended_id:
            continue
        if fid == P.BOARD_TELEMETRY_ID and m.dlc == telem.length:
            d = telem.decode(bytes(m.data), decode_choices=False)
            tm_t.append(m.timestamp)
            tm.append((float(d["Sx_X"]), float(d["Sx_Y"]), float(d["Err_X"]), float(d["Err_Y"])))  # type: ignore[arg-type, index]
            continue
        if fid == P.BOARD_STATUS_ID and m.dlc == status.length:
            d = status.decode(bytes(m.data), decode_choices=False)
            st_t.append(m.timestamp)
            st.append((int(d["Ctrl_State"]), int(d["Fault_Code"]), int(d["Tick_Overruns"])))  # type: ignore[arg-type, index, call-overload]
            continue
        node, cmd = P.split_id(fid)
        if node not in P.AXES:
            continue
        a = node - 1
        if cmd == enc_cmd and m.dlc == 8:
            pos, vel = enc.unpack(bytes(m.data))
            et[a].append(m.timestamp)
            eq[a].append(pos * two_pi)
            ev[a].append(vel * two_pi)
        elif cmd == torque_cmd and m.dlc == 4:
            (tau,) = trq.unpack(bytes(m.data))
            tt[a].append(m.timestamp)
            tv[a].append(tau)
    tma = np.array(tm, dtype=float).reshape(-1, 4)
    sta = np.array(st, dtype=np.int64).reshape(-1, 3)
    return TraceData(
        enc_t_s=[np.array(x) for x in et],
        enc_q_rad=[np.array(x) for x in eq],
        enc_qd_rad_s=[np.array(x) for x in ev],
        torque_t_s=[np.array(x) for x in tt],
        torque_Nm=[np.array(x) for x in tv],
        telem_t_s=np.array(tm_t),
        sx_m_s=tma[:, 0:2],
        err_m=tma[:, 2:4],
        status_t_s=np.array(st_t),
        status_state=sta[:, 0],
        status_fault=sta[:, 1],
        status_overruns=sta[:, 2],
        all_t_s=np.array(all_t),
        all_dlc=np.array(all_dlc, dtype=np.int64),
    )


def read_trace(path: Path | str) -> TraceData:
    """Read and decode a trace file."""
    return decode_frames(read_messages(path))


def summary(data: TraceData) -> dict[str, Any]:
    """Frame counts per kind (for metrics.json)."""
    return {
        "frames": int(data.all_dlc.size),
        "encoder_frames": [int(x.size) for x in data.enc_t_s],
        "torque_frames": [int(x.size) for x in data.torque_t_s],
        "telemetry_frames": int(data.telem_t_s.size),
        "status_frames": int(data.status_t_s.size),
    }
