"""What the Live screen says, read off the screen at 80×24 and 120×36 as an operator sees it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from console.tui.app import XilbenchApp
from link.run import SampleBatch
from tests.console.console_helpers import screen_text

SIZES = pytest.mark.parametrize("size", [(80, 24), (120, 36)], ids=["80x24", "120x36"])


def fill_a1(app: Any) -> None:
    """An A1 run 30 s in: both modules in one process, its rtt_s column zeros (the signals
    table's layout), as ``link.runs.direct_run`` streams it."""
    m = app.model
    m.begin("A1", "accelerated", {"I+II": "in-process"})
    m.clock = lambda: (m.started_at or 0.0) + 3.0
    m.started("20261213-080000-A1-aaaa", Path("runs/x"), 600.0)
    t = np.arange(3000) * 0.01
    cols = {
        "vehicle_speed_mps": 5 + np.sin(t), "vehicle_speed_ref_mps": 5 + np.sin(t),
        "fc_power_w": 2e4 + 0 * t, "battery_power_w": 1e3 * np.sin(t),
        "battery_soc_pct": 60 - 1e-5 * t, "motor_torque_nm": 50 * np.sin(t),
        "rtt_s": 0 * t,
    }  # fmt: skip
    m.ingest([SampleBatch(t, cols)], [])
    app.action_tab("live")
    app.live_pane.page = 1  # a short terminal shows the roundtrip on the second page
    app.live_pane.show(m, [])


@SIZES
async def test_a1_shows_no_link_and_no_roundtrip(tmp_path: Path, size: tuple[int, int]) -> None:
    app = XilbenchApp(runs_dir=tmp_path)
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        fill_a1(app)
        await pilot.pause()
        screen = screen_text(app)
        assert "RTT   — (no link in this run)" in screen
        assert "RTT   now" not in screen and "p99" not in screen
        assert app.model.rtt.received == 0 and app.model.series("rtt_s") is None
        # the plot's title says so (as much of it as fits the plot's width)
        want = "Roundtrip — no link" if size == (80, 24) else "Roundtrip delay — no link in this"
        assert want in screen
