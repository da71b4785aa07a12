"""ctypes binding of the firmware's lockstep SIL library (``firmware/ports/sil``).

``build/sil-float/libnsm_sil.so`` and ``build/sil-fixed/libnsm_sil.so`` (built
by ``make ports-host``) expose a flat C API around the firmware application
(``nsm_app``): parameters by name, init, simulated time, a CAN receive queue,
one tick, a CAN transmit queue and a status snapshot.

The library keeps one global application instance per loaded copy; this
module loads each variant once per process, so one lockstep run at a time per
variant (the harness re-initialises it at the start of every run).

Environment: ``NSM_SIL_LIB=/path/libnsm_sil.so`` overrides the path for both
variants; ``NSM_SIL_LIB_DIR=DIR`` looks in ``DIR/{float,fixed}/`` and
``DIR/sil-{float,fixed}/`` instead of ``build/``.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
VARIANTS: tuple[str, ...] = ("float", "fixed")

#: Firmware preset and law names (firmware/ports/common/nsm_params.c; DBC Ctrl_Law).
PRESETS: dict[str, int] = {"paper-a": 0, "paper-b": 1, "tuned": 2}
LAWS: dict[str, int] = {"nsmc": 0, "adaptive": 1, "pd": 2, "jt_pd": 3}
#: Ctrl_State values of Board_Status (nsm_app.h; DBC VAL_ 513 Ctrl_State).
STATES: dict[int, str] = {
    0: "BOOT",
    1: "WAIT_DRIVES",
    2: "ENABLING",
    3: "APPROACH",
    4: "TRACKING",
    5: "HOLD",
    6: "FAULT",
    7: "STOPPED",
}
STATE_TRACKING = 4
STATE_FAULT = 6
STATE_STOPPED = 7
#: Fault_Code values (DBC VAL_ 513 Fault_Code).
FAULTS: dict[int, str] = {
    0: "NONE",
    1: "FEEDBACK_TIMEOUT",
    2: "FEEDBACK_STALE",
    3: "BAD_MEASUREMENT",
    4: "NONFINITE_OUTPUT",
    5: "DRIVE_ERROR",
    6: "DRIVE_LEFT_CLOSED_LOOP",
    7: "ENABLE_TIMEOUT",
    8: "JOINT_LIMIT",
    9: "WORKSPACE_LIMIT",
    10: "SINGULARITY",
    11: "TICK_OVERRUN",
    12: "CAN_BUS_OFF",
    13: "CAN_ERROR_PASSIVE",
    14: "ESTOP",
    15: "ASSERT",
    16: "CONFIG_INVALID",
}


class SilLibraryError(RuntimeError):
    """The library is missing, cannot be loaded, or refused a call."""


def library_path(variant: str) -> Path:
    """Where the library of ``variant`` ('float' or 'fixed') is expected."""
    if variant not in VARIANTS:
        raise SilLibraryError(f"unknown variant {variant!r} (float or fixed)")
    env = os.environ.get("NSM_SIL_LIB")
    if env:
        return Path(env)
    d = os.environ.get("NSM_SIL_LIB_DIR")
    if d:
        for cand in (Path(d) / variant / "libnsm_sil.so", Path(d) / f"sil-{variant}" / "libnsm_sil.so"):
            if cand.exists():
                return cand
        return Path(d) / f"sil-{variant}" / "libnsm_sil.so"
    return REPO_ROOT / "build" / f"sil-{variant}" / "libnsm_sil.so"


class _Status(ctypes.Structure):
    """Mirror of ``nsm_sil_status`` (firmware/ports/sil/nsm_sil.h); keep in step with the header."""

    _fields_ = [
        ("state", ctypes.c_uint32),
        ("fault", ctypes.c_uint32),
        ("fault_axis", ctypes.c_uint32),
        ("law", ctypes.c_uint32),
        ("tau_cmd_Nm", ctypes.c_double * 2),
        ("x_m", ctypes.c_double * 2),
        ("dx_m", ctypes.c_double * 2),
        ("sx_m_s", ctypes.c_double * 2),
        ("xd_ref_m", ctypes.c_double * 2),
        ("ticks", ctypes.c_uint32),
        ("ctrl_steps", ctypes.c_uint32),
        ("overruns", ctypes.c_uint32),
        ("rx_frames", ctypes.c_uint32),
        ("tx_frames", ctypes.c_uint32),
        ("tx_failed", ctypes.c_uint32),
    ]


_loaded: dict[Path, ctypes.CDLL] = {}


class SilLib:
    """One variant of the SIL library.

    The raw ctypes functions used in the lockstep hot loop are attributes
    (``rx_push``, ``tick``, ``set_time_us``, ``tx_pop``) so the harness can
    bind them to locals.
    """

    def __init__(self, variant: str = "float", path: str | Path | None = None) -> None:
        p = Path(path) if path is not None else library_path(variant)
        if not p.exists():
            raise SilLibraryError(
                f"SIL library not found: {p}\n"
                "  build it with `make ports-host` (or run `make sil`, which builds it)"
            )
        p = p.resolve()
        lib = _loaded.get(p)
        if lib is None:
            try:
                lib = ctypes.CDLL(str(p))
            except OSError as e:
                raise SilLibraryError(f"cannot load {p}: {e}") from e
            _setup(lib)
            _loaded[p] = lib
        self.path = p
        self.lib = lib
        self.variant = lib.nsm_sil_variant().decode() if hasattr(lib, "nsm_sil_variant") else variant
        self.rx_push = lib.nsm_sil_rx_push
        self.tx_pop = lib.nsm_sil_tx_pop
        self.tick = lib.nsm_sil_tick
        self.set_time_us = lib.nsm_sil_set_time_us
        self._status = _Status()

    # --- parameters -----------------------------------------------------------

    def last_error(self) -> str:
        """The library's last error message."""
        s = self.lib.nsm_sil_last_error()
        return s.decode(errors="replace") if s else ""

    def params_reset(self) -> None:
        """All parameters back to their defaults."""
        self.lib.nsm_sil_params_reset()

    def param_names(self) -> list[str]:
        """Names of every parameter the library accepts."""
        n = int(self.lib.nsm_sil_param_count())
        return [self.lib.nsm_sil_param_name(i).decode() for i in range(n)]

    def param_help(self) -> dict[str, str]:
        """``{name: help text}`` for every parameter."""
        n = int(self.lib.nsm_sil_param_count())
        out = {}
        for i in range(n):
            h = self.lib.nsm_sil_param_help(i)
            out[self.lib.nsm_sil_param_name(i).decode()] = h.decode() if h else ""
        return out

    def param_set(self, key: str, value: float) -> None:
        """Set one parameter; raises :class:`SilLibraryError` with the library's message if refused."""
        rc = self.lib.nsm_sil_param_set(key.encode(), float(value))
        if rc != 0:
            raise SilLibraryError(f"firmware parameter {key}={value!r} refused: {self.last_error() or rc}")

    def param_get(self, key: str) -> float:
        """Current value of a parameter."""
        ok = ctypes.c_int(0)
        v = self.lib.nsm_sil_param_get(key.encode(), ctypes.byref(ok))
        if not ok.value:
            raise SilLibraryError(f"unknown firmware parameter {key!r}")
        return float(v)

    def init(self) -> None:
        """(Re)initialise the application from the current parameters (state BOOT, time 0)."""
        rc = self.lib.nsm_sil_init()
        if rc != 0:
            raise SilLibraryError(f"nsm_sil_init failed ({rc}): {self.last_error()}")

    # --- run time -------------------------------------------------------------

    def status(self) -> _Status:
        """Fresh status snapshot (the same object is refilled on every call)."""
        self.lib.nsm_sil_get_status(ctypes.byref(self._status))
        return self._status

    def pop_all(self) -> Iterator[tuple[int, bytes]]:
        """Pop every queued TX frame as ``(id, data)``."""
        fid, dlc, buf = ctypes.c_uint32(), ctypes.c_uint8(), (ctypes.c_uint8 * 8)()
        while self.tx_pop(ctypes.byref(fid), ctypes.byref(dlc), buf) == 1:
            yield fid.value, bytes(buf[: dlc.value])

    def request_estop(self) -> None:
        self.lib.nsm_sil_request_estop()

    def clear_faults(self) -> None:
        self.lib.nsm_sil_clear_faults()

    def report_overrun(self) -> None:
        self.lib.nsm_sil_report_overrun()

    def ctrl_step(self, q: Any, qd: Any, xd: Any, vd: Any, ad: Any) -> tuple[float, float]:
        """The bare control law on one sample (``nsm_sil_ctrl_step``), for unit tests."""
        arr = ctypes.c_double * 2
        out = arr()
        self.lib.nsm_sil_ctrl_step(arr(*q), arr(*qd), arr(*xd), arr(*vd), arr(*ad), out)
        return out[0], out[1]


def _setup(lib: ctypes.CDLL) -> None:
    u8p = ctypes.POINTER(ctypes.c_uint8)
    spec: dict[str, tuple[Any, list[Any]]] = {
        "nsm_sil_params_reset": (None, []),
        "nsm_sil_param_set": (ctypes.c_int, [ctypes.c_char_p, ctypes.c_double]),
        "nsm_sil_param_get": (ctypes.c_double, [ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]),
        "nsm_sil_param_count": (ctypes.c_int, []),
        "nsm_sil_param_name": (ctypes.c_char_p, [ctypes.c_int]),
        "nsm_sil_param_help": (ctypes.c_char_p, [ctypes.c_int]),
        "nsm_sil_last_error": (ctypes.c_char_p, []),
        "nsm_sil_init": (ctypes.c_int, []),
        "nsm_sil_set_time_us": (None, [ctypes.c_uint64]),
        # c_char_p accepts a bytes object directly (no copy into a ctypes array)
        "nsm_sil_rx_push": (ctypes.c_int, [ctypes.c_uint32, ctypes.c_uint8, ctypes.c_char_p]),
        "nsm_sil_tick": (None, []),
        "nsm_sil_tx_pop": (
            ctypes.c_int,
            [ctypes.POINTER(ctypes.c_uint32), ctypes.POINTER(ctypes.c_uint8), u8p],
        ),
        "nsm_sil_get_status": (None, [ctypes.POINTER(_Status)]),
        "nsm_sil_request_estop": (None, []),
        "nsm_sil_clear_faults": (None, []),
        "nsm_sil_report_overrun": (None, []),
        "nsm_sil_variant": (ctypes.c_char_p, []),
    }
    missing = []
    for name, (res, args) in spec.items():
        try:
            f = getattr(lib, name)
        except AttributeError:
            missing.append(name)
            continue
        f.restype = res
        f.argtypes = args
    if missing:
        raise SilLibraryError(f"SIL library lacks {', '.join(missing)} (rebuild it: make ports-host)")
    if hasattr(lib, "nsm_sil_ctrl_step"):
        d2 = ctypes.c_double * 2
        lib.nsm_sil_ctrl_step.restype = ctypes.c_int
        lib.nsm_sil_ctrl_step.argtypes = [d2, d2, d2, d2, d2, d2]
