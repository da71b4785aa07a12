"""docs/protocol.md against the DBC (the one source of truth), so the page cannot drift.

Parses the page's message table, its value lists ("Value tables") and its
fault table ("Faults, timeouts and what clears them") and compares each with
firmware/protocol/nsmc_arm.dbc; also the drive settings of "Configuring real
drives" with the rates the emulated drives (sim.drive.DriveConfig) assume.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import cantools
import cantools.database
import pytest

from sim.drive import DriveConfig

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "protocol.md"
DBC = ROOT / "firmware" / "protocol" / "nsmc_arm.dbc"


@pytest.fixture(scope="module")
def db() -> cantools.database.can.Database:
    d = cantools.database.load_file(str(DBC))
    assert isinstance(d, cantools.database.can.Database)
    return d


@pytest.fixture(scope="module")
def doc() -> str:
    return DOC.read_text()


def _section(doc: str, heading: str) -> str:
    """Text of the section under ``heading`` (a Markdown heading line) up to the next heading of any level."""
    m = re.search(rf"^#+ {re.escape(heading)}\n(.*?)(?=^#+ |\Z)", doc, re.DOTALL | re.MULTILINE)
    assert m, f"docs/protocol.md has no section '{heading}'"
    return m.group(1)


def _table_after(text: str, header_start: str) -> list[list[str]]:
    """Rows (cells) of the Markdown table whose header line starts with ``header_start``.

    The table ends at the first line that does not start with '|', so a blank
    line inside a table cuts the rows after it off (as Markdown renders it).
    """
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.startswith(header_start)), None)
    assert start is not None, f"no table with header '{header_start}'"
    rows = []
    for ln in lines[start + 2 :]:  # skip header and separator
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", ln.strip())[1:-1]])
    return rows


def _expand_axis(name: str) -> list[str]:
    return [name.replace("AxisN", f"Axis{n}") for n in (1, 2)] if "AxisN" in name else [name]


def _choices(db: cantools.database.can.Database, msg: str, sig: str) -> dict[int, str]:
    choices: dict[Any, Any] = dict(db.get_message_by_name(msg).get_signal_by_name(sig).choices or {})
    return {int(k): str(v) for k, v in choices.items()}


def test_message_table_matches_dbc(db: cantools.database.can.Database, doc: str) -> None:
    rows = _table_after(_section(doc, "Messages"), "| id | name |")
    seen: set[str] = set()
    for row in rows:
        ids_cell, name, dlc, signals_cell = row[0], row[1], row[3], row[-1]
        ids = [int(x, 16) for x in re.findall(r"0x[0-9A-Fa-f]+", ids_cell)]
        names = _expand_axis(name)
        assert len(ids) == len(names), (ids_cell, name)
        words = set(re.findall(r"\w+", signals_cell))
        for frame_id, n in zip(ids, names, strict=True):
            m = db.get_message_by_name(n)
            assert (m.frame_id, m.length) == (frame_id, int(dlc)), n
            assert {sig.name for sig in m.signals} <= words, f"{n}: signals missing from the table"
            seen.add(n)
    assert seen == {m.name for m in db.messages}


def _value_lists(doc: str) -> list[tuple[str, list[tuple[str, str]], dict[int, str]]]:
    """Each bullet of "Value tables": (signal, [(signal, message), ...], {value: name})."""
    text = _section(doc, "Messages")
    block = text[text.index("Value tables") :]
    block = block[: block.index("\n\n", block.index("\n- "))]
    out = []
    for bullet in re.split(r"\n- ", block)[1:]:
        flat = " ".join(bullet.split())
        m = re.match(r"(\w+) \(([^)]*)\): (.*)", flat)
        assert m, f"value list bullet not of the form 'Signal (Message...): v NAME, ...': {flat[:60]}"
        signal, paren, rest = m.groups()
        where = [(signal, paren.split(",")[0].split(";")[0].split()[0])]
        where += re.findall(r"also (\w+) of (\w+)", paren)
        listed = rest.split(". ")[0].rstrip(".")
        pairs = re.findall(r"(0x[0-9A-Fa-f]+|\d+) ([A-Z][A-Z0-9_]*)", listed)
        assert pairs, flat[:60]
        values = {int(v, 0): n for v, n in pairs}
        assert len(values) == len(pairs), f"{signal}: a value listed twice"
        out.append((signal, where, values))
    return out


def test_value_lists_are_the_dbc_tables(db: cantools.database.can.Database, doc: str) -> None:
    covered: set[tuple[str, str]] = set()
    for signal, where, values in _value_lists(doc):
        for sig, msg in where:
            for name in _expand_axis(msg):
                assert values == _choices(db, name, sig), f"docs/protocol.md {signal} != DBC {name}.{sig}"
                covered.add((name, sig))
    in_dbc = {(m.name, s.name) for m in db.messages for s in m.signals if s.choices}
    assert in_dbc - covered == set(), "DBC value tables the page does not list"


def test_fault_table_lists_every_fault_code(db: cantools.database.can.Database, doc: str) -> None:
    rows = _table_after(_section(doc, "Faults, timeouts and what clears them"), "| fault | detected |")
    listed = {}
    for row in rows:
        m = re.fullmatch(r"([A-Z_]+) \((\d+)\)", row[0])
        assert m, row[0]
        listed[int(m.group(2))] = m.group(1)
    assert listed == {k: v for k, v in _choices(db, "Board_Status", "Fault_Code").items() if k != 0}


def test_no_stale_statements(doc: str) -> None:
    assert "not yet in the DBC" not in doc
    assert "0x800)" not in doc and "(0x4000)" not in doc  # ODrive 0.5's watchdog / estop bits
    assert "ODrive firmware 0.6.x CAN Simple" in doc and "ODrive firmware 0.6.x CAN Simple" in DBC.read_text()


def test_configured_rates_are_what_the_emulated_drives_assume(doc: str) -> None:
    """The odrivetool settings of "Configuring real drives" give the drive sim.drive emulates."""
    text = _section(doc, "Configuring real drives")
    settings = dict(re.findall(r"^odrv0\.([\w.]+) = ([^\s#]+)", text, re.MULTILINE))
    cfg = DriveConfig()
    assert float(settings["axis0.config.can.heartbeat_msg_rate_ms"]) == cfg.heartbeat_ms
    assert float(settings["axis0.config.can.encoder_msg_rate_ms"]) == cfg.encoder_ms
    assert settings["axis0.config.enable_watchdog"] == "True"
    assert (
        cfg.watchdog_ms is not None
        and float(settings["axis0.config.watchdog_timeout"]) * 1e3 == cfg.watchdog_ms
    )
    assert settings["can.config.baud_rate"] == "1000000"
    assert settings["axis0.controller.config.control_mode"] == "ControlMode.TORQUE_CONTROL"
