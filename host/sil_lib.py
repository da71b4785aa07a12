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
import functools
import os
import struct
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from host.vocab import (
    FAULT_NAMES,
    LAWS,
    PRESETS,
    STATE_FAULT,
    STATE_NAMES,
    STATE_STOPPED,
    STATE_TRACKING,
)

REPO_ROOT: Path = Path(__file__).resolve().parent.parent
VARIANTS: tuple[str, ...] = ("float", "fixed")

#: Ctrl_State and Fault_Code names: the DBC's value tables (host.vocab; the C enums nsm_app.h, nsm_err.h
#: are checked against them by the tests). PRESETS, LAWS, STATE_* are host.vocab's too.
STATES: dict[int, str] = STATE_NAMES
FAULTS: dict[int, str] = FAULT_NAMES
__all__ = [
    "FAULTS", "LAWS", "PRESETS", "STATES", "STATE_FAULT", "STATE_STOPPED", "STATE_TRACKING",
    "STATUS_VERSION", "STEP_FRAME", "STEP_FRAMES", "STEP_FRAME_HEAD", "STEP_IN", "STEP_IO_SIZE", "STEP_OUT",
    "STEP_OUT_OFFSET", "STEP_RX_OFFSET", "STEP_TX_OFFSET", "VARIANTS", "SilLib", "SilLibraryError", "library_path",
]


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


_I = ctypes.c_int32
_U = ctypes.c_uint32
_D = ctypes.c_double
#: Layout version of nsm_sil_status this mirror follows (NSM_SIL_STATUS_VERSION).
STATUS_VERSION = 1


class _Status(ctypes.Structure):
    """Mirror of ``nsm_sil_status`` (firmware/ports/sil/nsm_sil.h, version 1); checked against
    ``nsm_sil_status_size()`` and the version field when the library is loaded."""

    _fields_ = [
        ("version", _I),
        ("initialised", _I),
        ("config_ok", _I),
        ("state", _I),
        ("fault", _I),
        ("fault_axis", _I),
        ("law", _I),
        ("flags", _I),
        ("ticks", _U),
        ("rx_frames", _U),
        ("rx_malformed", _U),
        ("rx_unknown", _U),
        ("rx_ignored", _U),
        ("rx_bad_value", _U),
        ("tx_frames", _U),
        ("tx_failed", _U),
        ("ctrl_steps", _U),
        ("torque_holds", _U),
        ("torque_zeroed", _U),
        ("overruns", _U),
        ("tick_time_last_us", _U),
        ("tick_time_max_us", _U),
        ("watchdog_refreshes", _U),
        ("fault_output_calls", _U),
        ("fault_output", _I),
        ("rx_pending", _U),
        ("tx_pending", _U),
        ("hb_age_ticks", _U * 2),
        ("enc_age_ticks", _U * 2),
        ("drive_axis_state", _U * 2),
        ("drive_axis_error", _U * 2),
        ("ctrl_started", _I),
        ("time_s", _D),
        ("tau_cmd_Nm", _D * 2),
        ("tau_Nm", _D * 2),
        ("x_m", _D * 2),
        ("dx_m", _D * 2),
        ("dxd_m_s", _D * 2),
        ("sx_m_s", _D * 2),
        ("se_m_s", _D * 2),
        ("xr_dot_m_s", _D * 2),
        ("qr_dot_rad_s", _D * 2),
        ("sq_rad_s", _D * 2),
        ("qdd_cont_rad_s2", _D * 2),
        ("nn_Nm", _D * 2),
        ("ref_x_m", _D * 2),
        ("ref_xd_m_s", _D * 2),
        ("ref_xdd_m_s2", _D * 2),
        ("w", (_D * 4) * 2),
        ("sigma_s", _D * 2),
        ("sd_m_s", _D * 2),
        ("theta", _D * 5),
        ("q_rad", _D * 2),
        ("qd_rad_s", _D * 2),
    ]


#: nsm_sil_step_io (nsm_sil.h): frames per direction, the header's fields, one frame, the arrays' offsets.
STEP_FRAMES = 32
#: (t_us, n_rx) at offset 0 (tx_cap, at 8 + 4, is written once).
STEP_IN = struct.Struct("<QI")
#: (n_tx, state, fault, rx_refused, dx_m[0], dx_m[1]) at offset :data:`STEP_OUT_OFFSET`.
STEP_OUT = struct.Struct("<Iiiidd")
STEP_OUT_OFFSET = 16
#: One nsm_sil_frame: (id, dlc, 8 data bytes).
STEP_FRAME = struct.Struct("<IB3x8s")
#: The id and dlc of a :data:`STEP_FRAME` (its data follows 3 pad bytes later).
STEP_FRAME_HEAD = struct.Struct("<IB")
STEP_RX_OFFSET = 48
STEP_TX_OFFSET = STEP_RX_OFFSET + STEP_FRAMES * STEP_FRAME.size
STEP_IO_SIZE = STEP_TX_OFFSET + STEP_FRAMES * STEP_FRAME.size

_loaded: dict[Path, ctypes.CDLL] = {}


class SilLib:
    """One variant of the SIL library.

    The raw ctypes functions used in the lockstep hot loop are public attributes
    (``rx_push``, ``tick``, ``set_time_us``, ``tx_pop``, ``refresh_status`` with
    ``snapshot``) so the harness can bind them to locals.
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
        #: "float" or "fixed" (the library says "fixed-q16")
        self.variant_name = lib.nsm_sil_variant().decode()
        self.variant = "fixed" if self.variant_name.startswith("fixed") else "float"
        self.rx_push = lib.nsm_sil_rx_push
        self.tx_pop = lib.nsm_sil_tx_pop
        self.tick = lib.nsm_sil_tick
        self.set_time_us = lib.nsm_sil_set_time_us
        #: the status snapshot that :meth:`status` and :attr:`refresh_status` fill (one object per instance)
        self.snapshot = _Status()
        #: refill :attr:`snapshot` without the version check (the hot loop's call; :meth:`status` checks)
        self.refresh_status: Callable[[], None] = functools.partial(
            lib.nsm_sil_get_status, ctypes.byref(self.snapshot)
        )
        #: the buffer of :attr:`step` (an ``nsm_sil_step_io``: fill it with :data:`STEP_IN` and
        #: :data:`STEP_FRAME` at :data:`STEP_RX_OFFSET`, read :data:`STEP_OUT` and the TX frames)
        self.step_io = bytearray(STEP_IO_SIZE)
        struct.pack_into("<I", self.step_io, 12, STEP_FRAMES)  # tx_cap
        self._step_io_c = (ctypes.c_char * STEP_IO_SIZE).from_buffer(self.step_io)
        #: one lockstep tick in one call (``nsm_sil_step`` on :attr:`step_io`): push the RX frames, set
        #: the clock, tick, pop the TX frames; returns the tick's result (the hot loop's call)
        self.step: Callable[[], int] = functools.partial(lib.nsm_sil_step, ctypes.addressof(self._step_io_c))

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

    # --- the config store (SAVE / LOAD) ---------------------------------------

    def store_file(self, path: str | Path | None) -> None:
        """The board's persistent store: None none (the default), "" in memory (kept across :meth:`init`, a
        restart of the board), else a file (created at the first SAVE)."""
        arg = None if path is None else str(path).encode()
        if self.lib.nsm_sil_store_file(arg) != 0:
            raise SilLibraryError(f"config store {path}: {self.last_error()}")

    def store_erase(self) -> None:
        """Erase both store slots."""
        self.lib.nsm_sil_store_erase()

    def store_status(self) -> tuple[str, int]:
        """What the last :meth:`init` found in the store and the record's sequence number:
        ``("LOADED" | "EMPTY" | "LOST" | "NO_STORE", seq)``."""
        seq = ctypes.c_uint32(0)
        st = int(self.lib.nsm_sil_store_status(ctypes.byref(seq)))
        return ("LOADED", "EMPTY", "LOST", "NO_STORE")[st] if 0 <= st < 4 else str(st), int(seq.value)

    # --- run time -------------------------------------------------------------

    def status(self) -> _Status:
        """Fresh status snapshot (the same object is refilled on every call)."""
        self.refresh_status()
        if self.snapshot.version != STATUS_VERSION:
            raise SilLibraryError(
                f"nsm_sil_status version {self.snapshot.version}, host/sil_lib.py knows "
                f"{STATUS_VERSION}: update _Status"
            )
        return self.snapshot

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

    def set_health(
        self, tx_errors: int = 0, rx_errors: int = 0, bus_off: bool = False, error_passive: bool = False
    ) -> None:
        """What the firmware's CAN health reads from the next tick on."""
        if self.lib.nsm_sil_set_health(tx_errors, rx_errors, int(bus_off), int(error_passive)) != 0:
            raise SilLibraryError("nsm_sil_set_health: value out of range")

    def ctrl_step(self, q: Any, qd: Any, xd: Any, vd: Any, ad: Any) -> tuple[float, float]:
        """The bare control law on one sample (``nsm_sil_ctrl_step``), for unit tests."""
        arr = ctypes.c_double * 2
        out = arr()
        rc = self.lib.nsm_sil_ctrl_step(arr(*q), arr(*qd), arr(*xd), arr(*vd), arr(*ad), out)
        if rc != 0:
            raise SilLibraryError(f"nsm_sil_ctrl_step returned {rc}")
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
        "nsm_sil_tick": (ctypes.c_int, []),
        "nsm_sil_step": (ctypes.c_int, [ctypes.c_void_p]),
        "nsm_sil_step_io_size": (ctypes.c_uint32, []),
        "nsm_sil_tx_pop": (
            ctypes.c_int,
            [ctypes.POINTER(ctypes.c_uint32), ctypes.POINTER(ctypes.c_uint8), u8p],
        ),
        "nsm_sil_get_status": (None, [ctypes.POINTER(_Status)]),
        "nsm_sil_request_estop": (None, []),
        "nsm_sil_clear_faults": (None, []),
        "nsm_sil_report_overrun": (None, []),
        "nsm_sil_variant": (ctypes.c_char_p, []),
        "nsm_sil_status_size": (ctypes.c_uint32, []),
        "nsm_sil_param_unit": (ctypes.c_char_p, [ctypes.c_int]),
        "nsm_sil_set_health": (ctypes.c_int, [ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int]),
        "nsm_sil_store_file": (ctypes.c_int, [ctypes.c_char_p]),
        "nsm_sil_store_erase": (None, []),
        "nsm_sil_store_status": (ctypes.c_int, [ctypes.POINTER(ctypes.c_uint32)]),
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
    size = int(lib.nsm_sil_status_size())
    if size != ctypes.sizeof(_Status):
        raise SilLibraryError(
            f"nsm_sil_status is {size} bytes in the library, {ctypes.sizeof(_Status)} in host/sil_lib.py: "
            "the header changed (NSM_SIL_STATUS_VERSION); update _Status"
        )
    if int(lib.nsm_sil_step_io_size()) != STEP_IO_SIZE:
        raise SilLibraryError(
            f"nsm_sil_step_io is {lib.nsm_sil_step_io_size()} bytes in the library, {STEP_IO_SIZE} in "
            "host/sil_lib.py: update the STEP_* layout"
        )
    if hasattr(lib, "nsm_sil_ctrl_step"):
        d2 = ctypes.c_double * 2
        lib.nsm_sil_ctrl_step.restype = ctypes.c_int
        lib.nsm_sil_ctrl_step.argtypes = [d2, d2, d2, d2, d2, d2]
