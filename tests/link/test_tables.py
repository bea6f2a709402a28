"""A node's table rows: rows added one by one (real time, lock step) and as blocks
(accelerated) come out as one batch of columns, in order."""

from __future__ import annotations

import numpy as np
import pytest

from link.node.tables import TableRows
from link.protocol import wire as w


def test_rows_and_blocks_come_out_in_order_as_columns() -> None:
    rows = TableRows(w.Table.SIGNALS, w.Role.I)
    rows.add(5, {"time_s": 0.05, "x": 1.0})
    rows.add_block(6, ["time_s", "x"], np.array([[0.06, 2.0], [0.07, 3.0]]))
    rows.add(8, {"x": 4.0, "time_s": 0.08})  # by name, not by position
    assert len(rows) == 4
    batch = rows.take()
    assert batch is not None and batch.first_step == 5
    np.testing.assert_array_equal(batch.columns["x"], [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(batch.columns["time_s"], [0.05, 0.06, 0.07, 0.08])
    assert rows.published == 4 and len(rows) == 0 and rows.take() is None
    rows.add_block(9, ["time_s", "x"], np.array([[0.09, 5.0]]))
    again = rows.take()
    assert again is not None and again.first_step == 9


def test_a_block_with_other_columns_is_refused() -> None:
    rows = TableRows(w.Table.SIGNALS, w.Role.II)
    rows.add(0, {"time_s": 0.0, "v": 1.0})
    with pytest.raises(ValueError, match="columns changed"):
        rows.add_block(1, ["time_s", "w"], np.zeros((1, 2)))


def test_a_batch_encodes_and_decodes_unchanged() -> None:
    rows = TableRows(w.Table.LINK, w.Role.I)
    rows.add_block(0, ["seq", "rtt_s"], np.array([[0.0, 0.4], [1.0, 0.41]]))
    batch = rows.take()
    assert batch is not None
    msg = w.decode(w.encode_table("run", 1, 0, 0, batch), "run")
    np.testing.assert_array_equal(msg.body.columns["rtt_s"], [0.4, 0.41])
