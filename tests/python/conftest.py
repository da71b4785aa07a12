"""Shared pytest setup for the Python tests: import path and generic CAN fixtures."""

from __future__ import annotations

import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))


@pytest.fixture
def can_bus_pair() -> Iterator[tuple[object, object]]:
    """Two python-can ``virtual`` buses on a fresh channel: ``(device_bus, host_bus)``.

    Both keep the sender's timestamps (``preserve_timestamps=True``), so frames
    stamped with simulated time arrive with it. Shut down after the test.
    """
    import can

    channel = f"pytest-{uuid.uuid4().hex}"
    device = can.Bus(
        interface="virtual", channel=channel, receive_own_messages=False, preserve_timestamps=True
    )
    host = can.Bus(interface="virtual", channel=channel, receive_own_messages=False, preserve_timestamps=True)
    try:
        yield device, host
    finally:
        device.shutdown()
        host.shutdown()
