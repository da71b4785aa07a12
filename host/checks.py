"""Pass/fail checks of a run: the scenario's ``[thresholds]`` against a metrics dict.

Pure functions of the scenario and the metrics (no run, no library): the lockstep run, the
faulted run (:mod:`host.runs`) and ``nsm-analyze`` (a recorded trace) judge with the same code.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from host.scenario import Scenario
from host.vocab import STATE_FAULT, STATE_NAMES


def check_thresholds(scn: Scenario, m: dict[str, Any]) -> list[dict[str, Any]]:
    """Evaluate ``[thresholds]``: one ``{name, value, limit, ok}`` per configured check."""
    th = scn.values["thresholds"]
    checks: list[dict[str, Any]] = []

    def add(name: str, value: Any, limit: Any, ok: bool) -> None:
        checks.append({"name": name, "value": value, "limit": limit, "ok": bool(ok)})

    if th["require_tracking"]:
        add("reached_tracking", m["reached_tracking"], True, m["reached_tracking"])
    if not th["allow_fault"]:
        add("no_fault", m["final_fault"], "NONE", m["final_state"] != STATE_NAMES[STATE_FAULT])
    for key in ("rms_window_mm", "rms_track_mm", "max_window_mm", "settle_1mm_s"):
        lim = th[key]
        if lim is None:
            continue
        v = m.get(key)
        add(key, v, lim, v is not None and v <= lim)
    if th["peak_torque_Nm"] is not None:
        v = m.get("peak_torque_Nm")
        add(
            "peak_torque_Nm",
            v,
            th["peak_torque_Nm"],
            v is not None and all(a <= b for a, b in zip(v, th["peak_torque_Nm"], strict=True)),
        )
    if th["tv_ratio"] is not None:
        v = m.get("tv_ratio")
        add(
            "tv_ratio",
            v,
            th["tv_ratio"],
            v is not None and all(x is not None and x <= th["tv_ratio"] for x in v),
        )
    return checks


#: Metrics of the tracking segment after a recovery (``metrics["after_recovery"]``).
AFTER_RECOVERY_KEYS = (
    "tracking_start_s",
    "tracking_s",
    "rms_track_mm",
    "rms_window_mm",
    "max_window_mm",
    "settle_1mm_s",
    "peak_torque_Nm",
    "tv_ratio",
)


def fault_checks(scn: Scenario, m: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The ``[thresholds]`` that judge the injected faults, from the metrics of :func:`host.runs.run_scenario`
    (``m["fault"]``: :func:`outcome_summary`; ``m["after_recovery"]``): ``expect_fault``,
    ``zero_torque_ms``, ``require_recovery``, ``recovery_rms_window_mm``, and always: no NaN/Inf
    torque commanded."""
    th = scn.values["thresholds"]
    f = m["fault"]

    def check(name: str, value: Any, limit: Any, ok: bool) -> dict[str, Any]:
        return {"name": name, "value": value, "limit": limit, "ok": bool(ok)}

    out = [check("no_nonfinite_torque", f["nonfinite_torques"], 0, f["nonfinite_torques"] == 0)]
    if th["expect_fault"] is not None:
        out.append(check("fault_code", f["code"], th["expect_fault"], f["code"] == th["expect_fault"]))
    lim = th["zero_torque_ms"]
    if lim is not None:
        v = f["zero_torque_from_ms"]
        out.append(check("zero_torque_ms", v, lim, v is not None and v <= lim))
    if th["require_recovery"]:
        out.append(check("recovered", f["recovered"], True, bool(f["recovered"])))
    lim = th["recovery_rms_window_mm"]
    if lim is not None:
        v = (m.get("after_recovery") or {}).get("rms_window_mm")
        out.append(check("recovery_rms_window_mm", v, lim, v is not None and v <= lim))
    return out
