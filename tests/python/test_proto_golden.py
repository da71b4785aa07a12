"""Golden CAN vectors against the DBC (the one source of truth).

(a) cantools encoding of each vector's values equals the committed bytes, so a
    DBC change that the vectors (and the C codec checked against them in
    tests/unity/test_proto.c) do not follow fails here;
(b) decoding the bytes gives the values back;
(c) the committed C header is the one rendered from the committed JSON;
(d) the C enums/defines that mirror DBC value tables and ids agree with the DBC.
"""

from __future__ import annotations

import json
import math
import re
import struct
import sys
from pathlib import Path
from typing import Any

import cantools
import cantools.database
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "vectors"))

import make_golden  # noqa: E402  (tests/vectors is on sys.path from the line above)

CORE = ROOT / "firmware" / "core"


@pytest.fixture(scope="module")
def db() -> cantools.database.can.Database:
    return make_golden.load_db()


@pytest.fixture(scope="module")
def doc() -> dict[str, Any]:
    return json.loads(make_golden.JSON_PATH.read_text())


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def test_every_dbc_message_has_vectors(db: cantools.database.can.Database, doc: dict[str, Any]) -> None:
    names = {v["message"] for v in doc["vectors"]}
    assert names == {m.name for m in db.messages}


def test_vectors_cover_edges(doc: dict[str, Any]) -> None:
    by_msg: dict[str, list[dict[str, Any]]] = {}
    for v in doc["vectors"]:
        by_msg.setdefault(v["message"], []).append(v["signals"])
    tel = by_msg["Board_Telemetry"]
    assert any(s["Sx_X"] == 3.2767 for s in tel) and any(s["Err_Y"] == -0.32768 for s in tel)
    assert any(s["Axis_Error"] == 0xFFFFFFFF for s in by_msg["Axis1_Heartbeat"])
    assert any(s["Pos_Estimate"] == 1e6 for s in by_msg["Axis2_Get_Encoder_Estimates"])


def test_a_cantools_encoding_matches_committed_bytes(
    db: cantools.database.can.Database, doc: dict[str, Any]
) -> None:
    for i, v in enumerate(doc["vectors"]):
        msg = db.get_message_by_name(v["message"])
        assert msg.frame_id == v["id"], f"vector {i}: id"
        assert msg.length == v["dlc"], f"vector {i}: dlc"
        assert make_golden.encode(msg, v["signals"]).hex() == v["data"], f"vector {i} ({v['message']})"


def test_b_decoding_gives_values_back(db: cantools.database.can.Database, doc: dict[str, Any]) -> None:
    for i, v in enumerate(doc["vectors"]):
        msg = db.get_message_by_name(v["message"])
        if not msg.signals:
            assert v["data"] == "" and v["signals"] == {}
            continue
        got = msg.decode(bytes.fromhex(v["data"]), decode_choices=False, scaling=True)
        for name, want in v["signals"].items():
            sig = msg.get_signal_by_name(name)
            have = float(got[name])  # type: ignore[arg-type]
            if sig.is_float:
                assert have == _f32(float(want)) or (
                    math.copysign(1, have) == math.copysign(1, want) and have == 0
                )
            else:
                assert math.isclose(have, float(want), rel_tol=0, abs_tol=float(sig.scale) * 1e-6), (
                    f"vector {i} {v['message']}.{name}: {have} != {want}"
                )


def test_c_header_in_sync_with_json(doc: dict[str, Any]) -> None:
    assert make_golden.HEADER_PATH.read_text() == make_golden.render_header(doc)


def test_json_is_what_the_generator_writes(doc: dict[str, Any]) -> None:
    assert make_golden.JSON_PATH.read_text() == make_golden.render_json(make_golden.build_vectors())


def _c_enum(path: Path, prefix: str) -> dict[str, int]:
    """NAME -> value for 'PREFIXNAME = value' enum entries and '#define PREFIXNAME value'."""
    text = path.read_text()
    out: dict[str, int] = {}
    for m in re.finditer(rf"\b{prefix}([A-Z0-9_]+)\s*=\s*(0x[0-9A-Fa-f]+|\d+)", text):
        out[m.group(1)] = int(m.group(2), 0)
    for m in re.finditer(rf"#define\s+{prefix}([A-Z0-9_]+)\s+(0x[0-9A-Fa-f]+|\d+)u?\b", text):
        out[m.group(1)] = int(m.group(2), 0)
    return out


def _dbc_choices(db: cantools.database.can.Database, msg: str, sig: str) -> dict[str, int]:
    choices: dict[Any, Any] = dict(db.get_message_by_name(msg).get_signal_by_name(sig).choices or {})
    return {str(name): int(value) for value, name in choices.items()}


def test_d_fault_codes_match_dbc(db: cantools.database.can.Database) -> None:
    assert _c_enum(CORE / "nsm_err.h", "NSM_FAULT_") == _dbc_choices(db, "Board_Status", "Fault_Code")


def test_d_fault_names_of_the_firmware_match_dbc(db: cantools.database.can.Database) -> None:
    """nsm_app_fault_name's table (index = code), which the ports print, is the DBC's Fault_Code table."""
    text = (CORE / "nsm_app.c").read_text()
    body = re.search(r"nsm_app_fault_name\(nsm_fault f\)\s*\{.*?names\[\]\s*=\s*\{(.*?)\};", text, re.DOTALL)
    assert body is not None, "nsm_app_fault_name's name table not found"
    names = re.findall(r'"([A-Z0-9_]+)"', body.group(1))
    dbc = _dbc_choices(db, "Board_Status", "Fault_Code")
    assert {n: i for i, n in enumerate(names)} == dbc


def test_d_ctrl_states_match_dbc(db: cantools.database.can.Database) -> None:
    states = _c_enum(CORE / "nsm_app.h", "NSM_APP_")
    dbc = _dbc_choices(db, "Board_Status", "Ctrl_State")
    assert {k: states[k] for k in dbc} == dbc


def test_d_ctrl_laws_in_dbc_match_c(db: cantools.database.can.Database) -> None:
    laws = _c_enum(CORE / "nsm_ctrl.h", "NSM_LAW_")
    for name, value in _dbc_choices(db, "Board_Status", "Ctrl_Law").items():
        assert laws[name] == value, name


def test_d_drive_ids_and_values_match_dbc(db: cantools.database.can.Database) -> None:
    cmds = _c_enum(CORE / "nsm_proto.h", "NSM_CMD_")
    for m in db.messages:
        if m.name.startswith("Axis"):
            suffix = m.name.split("_", 1)[1].upper()
            assert cmds[suffix] == m.frame_id & 0x1F, m.name
            assert (m.frame_id >> 5) == int(m.name[4]), m.name
            dlc = _c_enum(CORE / "nsm_proto.h", "NSM_PROTO_DLC_")
            key = "ENCODER_ESTIMATES" if suffix == "GET_ENCODER_ESTIMATES" else suffix
            assert dlc[key] == m.length, m.name
    states = _c_enum(CORE / "nsm_proto.h", "NSM_AXIS_STATE_")
    dbc_states = _dbc_choices(db, "Axis1_Heartbeat", "Axis_State")
    for name, value in states.items():
        assert dbc_states[name] == value, name
    assert (
        _dbc_choices(db, "Axis1_Set_Controller_Mode", "Control_Mode")["TORQUE_CONTROL"]
        == (_c_enum(CORE / "nsm_proto.h", "NSM_CONTROL_MODE_")["TORQUE"])
    )
    assert (
        _dbc_choices(db, "Axis1_Set_Controller_Mode", "Input_Mode")["PASSTHROUGH"]
        == (_c_enum(CORE / "nsm_proto.h", "NSM_INPUT_MODE_")["PASSTHROUGH"])
    )
    # The whole ODrive 0.6 ODrive.Error table, both ways (0.5's AxisError values differ).
    errors = _c_enum(CORE / "nsm_proto.h", "NSM_AXIS_ERROR_")
    for axis in (1, 2):
        assert errors == _dbc_choices(db, f"Axis{axis}_Heartbeat", "Axis_Error")
    assert errors["WATCHDOG_TIMER_EXPIRED"] == 0x1000000 and errors["ESTOP_REQUESTED"] == 0x2000000
    # The codec's Control_Mode / Input_Mode limits are the DBC ranges' ends.
    limits = _c_enum(CORE / "nsm_proto.h", "NSM_PROTO_")
    mode = db.get_message_by_name("Axis1_Set_Controller_Mode")
    assert limits["CONTROL_MODE_MAX"] == mode.get_signal_by_name("Control_Mode").maximum
    assert limits["INPUT_MODE_MAX"] == mode.get_signal_by_name("Input_Mode").maximum
    board = {m.name: m for m in db.messages}
    assert board["Board_Status"].frame_id == 0x201 and board["Board_Telemetry"].frame_id == 0x202
