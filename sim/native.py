"""The plant's native kernels (``sim/native/sim_plant.c``, ``build/sim/libsim_plant.so``), through ctypes.

The hot loops of the lockstep SIL run in C when the library is built (``make sim-native``; ``make
setup`` and every SIL target build it): the drives' encoder PLL (:meth:`sim.drive.Drive._run_pll`,
8 samples per drive and millisecond), the arm's chipmunk substeps (:meth:`sim.arm.Arm.step`: set the
torques and step, 5 times per millisecond, calling chipmunk through the function pointers of pymunk's
own cffi binding) and, in one call per plant step (``sim_plant_step``, :class:`PlantIO`), both drives'
encoder update (the count, the PLL, the estimates and their frame data) followed by the arm's substeps
(:meth:`sim.plant.Plant.step_1ms`; :class:`sim.drive.NativeDrive` keeps its encoder state in the
call's buffer). The C code does the same double operations in the same order as the Python code,
which stays the reference: without the library (or with ``NSM_SIM_NATIVE=0``) the plant runs in
Python and gives the same bits (tests/python/test_sim_native.py compares the two).

:data:`LIB` is the loaded library or ``None``; :func:`describe` says which (the benchmarks print it).
"""

from __future__ import annotations

import ctypes
import os
import struct
import sys
from pathlib import Path

__all__ = ["LIB", "LIBRARY_PATH", "PLANT_IN", "ArmIO", "DriveIO", "PlantIO", "PllIO", "describe", "load"]

#: Where ``make sim-native`` puts the library (``NSM_SIM_LIB`` overrides it).
LIBRARY_PATH = Path(__file__).resolve().parent.parent / "build" / "sim" / "libsim_plant.so"


class PllIO(ctypes.Structure):
    """``sim_pll_io`` (sim_plant.h): one PLL run, all doubles."""

    _fields_ = [
        (name, ctypes.c_double)
        for name in ("pos", "vel", "c0", "dc", "dt", "kp_dt", "ki_dt", "snap", "n", "quantised")
    ]


class ArmIO(ctypes.Structure):
    """``sim_arm_io`` (sim_plant.h): chipmunk's functions and objects, the substep, friction, torques in, state out."""

    _fields_ = [
        ("space_step", ctypes.c_void_p),
        ("set_torque", ctypes.c_void_p),
        ("get_angle", ctypes.c_void_p),
        ("get_angular_velocity", ctypes.c_void_p),
        ("space", ctypes.c_void_p),
        ("body1", ctypes.c_void_p),
        ("body2", ctypes.c_void_p),
        ("h_s", ctypes.c_double),
        ("viscous_Nm_s_rad", ctypes.c_double * 2),
        ("coulomb_Nm", ctypes.c_double * 2),
        ("coulomb_eps_rad_s", ctypes.c_double),
        ("friction", ctypes.c_uint32),
        ("substeps", ctypes.c_uint32),
        ("tau_Nm", ctypes.c_double * 2),
        ("state", ctypes.c_double * 4),
    ]


class DriveIO(ctypes.Structure):
    """``sim_drive_io`` (sim_plant.h): one drive's encoder configuration and state, its encoder frame's data."""

    _fields_ = [
        *((name, ctypes.c_double) for name in (
            "cpr", "scale", "kp_1_s", "ki_1_s2", "pll_rate_hz",
            "pll_pos", "pll_vel", "last_turns", "last_s", "pos_est_turns", "vel_est_turns_s",
        )),
        ("count", ctypes.c_int64),
        *((name, ctypes.c_uint32) for name in ("enabled", "has_count", "has_last_turns", "has_last_s", "enc_valid")),
        ("enc_data", ctypes.c_uint8 * 8),
        ("pad", ctypes.c_uint32),
    ]


class PlantIO(ctypes.Structure):
    """``sim_plant_io`` (sim_plant.h): one plant step's inputs (joint state, time, torques), the arm, both drives."""

    _fields_ = [
        ("q_rad", ctypes.c_double * 2),
        ("qd_rad_s", ctypes.c_double * 2),
        ("now_s", ctypes.c_double),
        ("tau_Nm", ctypes.c_double * 2),
        ("h_s", ctypes.c_double),
        ("step_arm", ctypes.c_uint32),
        ("substeps", ctypes.c_uint32),
        ("arm", ctypes.c_void_p),
        ("drive", DriveIO * 2),
    ]


#: :class:`PlantIO`'s inputs, packed by :meth:`sim.plant.Plant.step_1ms` at offset 0: q_rad, qd_rad_s, now_s,
#: tau_Nm, h_s, step_arm, substeps.
PLANT_IN = struct.Struct("<8dII")


def load(path: Path | None = None) -> ctypes.CDLL | None:
    """The library at ``path`` (default ``NSM_SIM_LIB`` or :data:`LIBRARY_PATH`), or ``None`` if absent or disabled."""
    if os.environ.get("NSM_SIM_NATIVE", "1") == "0" or sys.byteorder != "little":  # the frame data: little-endian
        return None
    p = path or Path(os.environ.get("NSM_SIM_LIB") or LIBRARY_PATH)
    if not p.exists():
        return None
    try:
        lib = ctypes.CDLL(str(p))
    except OSError:
        return None
    try:
        lib.sim_pll_run.argtypes = [ctypes.c_void_p]
        lib.sim_pll_run.restype = ctypes.c_int
        lib.sim_arm_step.argtypes = [ctypes.c_void_p]
        lib.sim_arm_step.restype = None
        lib.sim_plant_step.argtypes = [ctypes.c_void_p]
        lib.sim_plant_step.restype = ctypes.c_uint32
        lib.sim_plant_io_size.argtypes = []
        lib.sim_plant_io_size.restype = ctypes.c_uint32
        if lib.sim_plant_io_size() != ctypes.sizeof(PlantIO):  # a library of other sources: rebuild it
            return None
    except AttributeError:  # a library older than these sources: rebuild it (make sim-native)
        return None
    return lib


#: The loaded library, or ``None`` (the plant then runs its Python loops).
LIB: ctypes.CDLL | None = load()


def describe() -> str:
    """One line: which implementation the plant's hot loops use."""
    if LIB is not None:
        p = Path(LIB._name)
        root = LIBRARY_PATH.parent.parent.parent
        return f"native ({p.relative_to(root) if p.is_relative_to(root) else p})"
    why = "NSM_SIM_NATIVE=0" if os.environ.get("NSM_SIM_NATIVE", "1") == "0" else "library not built: make sim-native"
    return f"Python ({why})"


assert PLANT_IN.size == PlantIO.arm.offset, "PLANT_IN does not match PlantIO"
