"""Rerun component values built straight from Arrow buffers.

Rerun's archetypes turn Python values into Arrow arrays with ``pyarrow.array``, and pyarrow's
first ``array`` call imports pandas (~0.3 s) to ask whether the value is a frame. A comparison
logs a few dozen small values and needs no pandas otherwise, so it builds them here: an
``Array`` of the component's own type is taken by Rerun as is.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pyarrow as pa
import rerun as rr


def _buffer(values: np.ndarray) -> pa.Buffer:
    return pa.py_buffer(np.ascontiguousarray(values))


def f64(values: Iterable[float] | float) -> pa.Array:
    """A float64 array (Rerun's ``Scalars``)."""
    a = np.atleast_1d(np.asarray(values, np.float64))
    return pa.Array.from_buffers(pa.float64(), len(a), [None, _buffer(a)])


def utf8(*texts: str) -> pa.Array:
    """A UTF-8 string array (``TextDocument``, ``TextLog`` and its level)."""
    raw = [t.encode("utf-8") for t in texts]
    offsets = np.cumsum([0, *map(len, raw)], dtype=np.int32)
    return pa.StringArray.from_buffers(len(raw), _buffer(offsets), pa.py_buffer(b"".join(raw)))


def _offsets(*ends: int) -> pa.Array:
    return pa.Array.from_buffers(pa.int32(), len(ends), [None, _buffer(np.array(ends, np.int32))])


def bar_chart(values: np.ndarray) -> list[rr.DescribedComponentBatch]:
    """``BarChart(values)`` for ``rec.log``: a one-dimensional float64 tensor."""
    a = np.asarray(values, np.float64).ravel()
    tensor = rr.components.TensorDataBatch._ARROW_DATATYPE
    shape_type, names_type, union = (tensor.field(i).type for i in range(3))
    dims = pa.Array.from_buffers(pa.uint64(), 1, [None, _buffer(np.array([len(a)], np.uint64))])
    shape = pa.ListArray.from_arrays(_offsets(0, 1), dims, type=shape_type)
    slot = [union.field(i).name for i in range(union.num_fields)].index("F64")
    children = [pa.nulls(0, union.field(i).type) for i in range(union.num_fields)]
    children[slot] = pa.ListArray.from_arrays(
        _offsets(0, len(a)), f64(a), type=union.field(slot).type
    )
    codes = _buffer(np.array([union.type_codes[slot]], np.int8))
    buffer = pa.Array.from_buffers(
        union, 1, [None, codes, _buffer(np.zeros(1, np.int32))], children=children
    )
    cell = pa.StructArray.from_arrays([shape, pa.nulls(1, names_type), buffer], fields=list(tensor))
    return [rr.components.TensorDataBatch(cell).described(rr.BarChart.descriptor_values())]
