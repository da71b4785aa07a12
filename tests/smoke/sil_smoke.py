"""Smoke check of libnsm_sil.so through ctypes (not the SIL harness: that lives in host/).

Usage: build/venv/bin/python tests/smoke/sil_smoke.py build/sil-float/libnsm_sil.so [...]

For each library: set parameters, init, tick 100 times with the simulated clock,
read the status (expects WAIT_DRIVES: no drive is talking) and check that no
Set_Input_Torque frame went out; then one direct controller step.
"""

from __future__ import annotations

import ctypes as C
import sys

TORQUE_IDS = {(1 << 5) | 0x0E, (2 << 5) | 0x0E}  # Axis1/2_Set_Input_Torque
BOARD_STATUS_ID = 0x201
WAIT_DRIVES = 1

V2 = C.c_double * 2


class Status(C.Structure):
    """Mirror of nsm_sil_status (firmware/ports/sil/nsm_sil.h, NSM_SIL_STATUS_VERSION 1)."""

    _fields_ = [
        (n, C.c_int32)
        for n in ("version", "initialised", "config_ok", "state", "fault", "fault_axis", "law", "flags")
    ] + [
        (n, C.c_uint32)
        for n in (
            "ticks", "rx_frames", "rx_malformed", "rx_unknown", "rx_ignored", "rx_bad_value", "tx_frames",
            "tx_failed", "ctrl_steps", "torque_holds", "torque_zeroed", "overruns", "tick_time_last_us",
            "tick_time_max_us", "watchdog_refreshes", "fault_output_calls",
        )
    ] + [
        ("fault_output", C.c_int32),
        ("rx_pending", C.c_uint32),
        ("tx_pending", C.c_uint32),
        ("hb_age_ticks", C.c_uint32 * 2),
        ("enc_age_ticks", C.c_uint32 * 2),
        ("drive_axis_state", C.c_uint32 * 2),
        ("drive_axis_error", C.c_uint32 * 2),
        ("ctrl_started", C.c_int32),
        ("time_s", C.c_double),
    ] + [
        (n, V2)
        for n in (
            "tau_cmd_Nm", "tau_Nm", "x_m", "dx_m", "dxd_m_s", "sx_m_s", "se_m_s", "xr_dot_m_s", "qr_dot_rad_s",
            "sq_rad_s", "qdd_cont_rad_s2", "nn_Nm", "ref_x_m", "ref_xd_m_s", "ref_xdd_m_s2",
        )
    ] + [
        ("w", (C.c_double * 4) * 2),
        ("sigma_s", V2),
        ("sd_m_s", V2),
        ("theta", C.c_double * 5),
        ("q_rad", V2),
        ("qd_rad_s", V2),
    ]


def load(path: str) -> C.CDLL:
    lib = C.CDLL(path)
    lib.nsm_sil_param_set.argtypes = [C.c_char_p, C.c_double]
    lib.nsm_sil_param_get.argtypes = [C.c_char_p, C.POINTER(C.c_int)]
    lib.nsm_sil_param_get.restype = C.c_double
    lib.nsm_sil_param_name.restype = C.c_char_p
    lib.nsm_sil_param_help.restype = C.c_char_p
    lib.nsm_sil_param_name.argtypes = [C.c_int]
    lib.nsm_sil_param_help.argtypes = [C.c_int]
    lib.nsm_sil_last_error.restype = C.c_char_p
    lib.nsm_sil_variant.restype = C.c_char_p
    lib.nsm_sil_set_time_us.argtypes = [C.c_uint64]
    lib.nsm_sil_tx_pop.argtypes = [C.POINTER(C.c_uint32), C.POINTER(C.c_uint8), C.POINTER(C.c_uint8)]
    lib.nsm_sil_get_status.argtypes = [C.POINTER(Status)]
    lib.nsm_sil_status_size.restype = C.c_uint32
    lib.nsm_sil_ctrl_step.argtypes = [C.POINTER(C.c_double)] * 6
    return lib


def smoke(path: str) -> None:
    lib = load(path)
    variant = lib.nsm_sil_variant().decode()
    assert lib.nsm_sil_status_size() == C.sizeof(Status), (lib.nsm_sil_status_size(), C.sizeof(Status))
    lib.nsm_sil_params_reset()
    names = [lib.nsm_sil_param_name(i).decode() for i in range(lib.nsm_sil_param_count())]
    for key, value in (("preset", 2), ("law", 0), ("est_scale", 0.1), ("kd1", 300.0), ("laps", 2)):
        rc = lib.nsm_sil_param_set(key.encode(), value)
        assert rc == 0, (key, rc, lib.nsm_sil_last_error())
    assert lib.nsm_sil_param_set(b"no_such_key", 1.0) == -1
    assert lib.nsm_sil_param_set(b"kd1", -1.0) == -2, lib.nsm_sil_last_error()
    ok = C.c_int(0)
    l1 = lib.nsm_sil_param_get(b"l1_est", C.byref(ok))
    assert ok.value == 1 and abs(l1 - 0.05) < 1e-12, l1
    assert lib.nsm_sil_init() == 0, lib.nsm_sil_last_error()

    ids: list[int] = []
    fid, dlc, data = C.c_uint32(), C.c_uint8(), (C.c_uint8 * 8)()
    for k in range(100):
        lib.nsm_sil_set_time_us(k * 1000)
        assert lib.nsm_sil_tick() == 0
        while lib.nsm_sil_tx_pop(C.byref(fid), C.byref(dlc), data):
            ids.append(fid.value)
    st = Status()
    lib.nsm_sil_get_status(C.byref(st))
    assert st.version == 1 and st.initialised == 1 and st.config_ok == 1
    assert st.state == WAIT_DRIVES, st.state
    assert st.ticks == 100 and st.watchdog_refreshes == 100 and st.fault_output == 0
    assert not TORQUE_IDS.intersection(ids), "torque frames sent in WAIT_DRIVES"
    assert ids.count(BOARD_STATUS_ID) == 10, ids.count(BOARD_STATUS_ID)

    lib.nsm_sil_ctrl_reset()
    tau = V2()
    rc = lib.nsm_sil_ctrl_step(V2(0.3, 1.2), V2(0.0, 0.0), V2(0.6, 0.0), V2(0.0, 0.25), V2(0.0, 0.0), tau)
    print(
        f"{path}: variant={variant} keys={len(names)} state=WAIT_DRIVES ticks={st.ticks} "
        f"frames={len(ids)} (status {ids.count(BOARD_STATUS_ID)}, telemetry {ids.count(0x202)}, torque 0) "
        f"ctrl_step rc={rc} tau=({tau[0]:.4f}, {tau[1]:.4f}) N*m"
    )


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    for p in argv[1:]:
        smoke(p)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
