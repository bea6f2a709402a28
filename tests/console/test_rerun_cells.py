"""Values built from Arrow buffers are what Rerun's own archetypes would have logged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from console.rerun.cells import bar_chart, f64, utf8


def test_cells_read_back_as_rerun_would_have_logged_them(tmp_path: Path) -> None:
    path = tmp_path / "cells.rrd"
    rec = rr.RecordingStream("cells", recording_id="r")
    rec.save(str(path))
    rec.set_time("t", duration=2.0)
    values = np.array([1.5, 0.0, -3.0])
    rec.log("/ours/bars", bar_chart(values), static=True)
    rec.log("/rerun/bars", rr.BarChart(values), static=True)
    rec.log("/ours/text", rr.TextDocument(utf8("héllo · τ")))
    rec.log("/rerun/text", rr.TextDocument("héllo · τ"))
    rec.log("/ours/x", rr.Scalars(f64(0.25)))
    rec.log("/rerun/x", rr.Scalars(0.25))
    rec.flush()
    rec.disconnect()
    store = rr.chunk.RrdReader(str(path)).store().stream().collect()
    for entity, index in (("bars", None), ("text", "t"), ("x", "t")):
        tables = [
            store.reader(index=index, contents=f"/{who}/{entity}").to_arrow_table()
            for who in ("ours", "rerun")
        ]
        (ours,), (theirs,) = ([f for f in t.schema if f.name.startswith("/")] for t in tables)
        assert ours.type == theirs.type
        strip = {b"rerun:entity_path"}
        assert {k: v for k, v in ours.metadata.items() if k not in strip} == {
            k: v for k, v in theirs.metadata.items() if k not in strip
        }
        a, b = (
            t.column(f.name).combine_chunks() for t, f in zip(tables, (ours, theirs), strict=True)
        )
        assert a.equals(b)  # type, union slot and values
