"""The compiled batch of the direct coupling is the per-exchange path, to the last bit."""

import numpy as np
import pytest

from link.runs.direct import SIGNALS, run_direct
from sim.cycles import load_cycle
from sim.modules import ModelDrivetrain, ModuleI, ModuleII
from sim.presets import load_preset


class PythonModelDrivetrain(ModelDrivetrain):
    """The motor model behind the ``Drivetrain`` protocol, as a bench is: no compiled batch."""


@pytest.mark.parametrize("preset_name", ["default", "paper"])
def test_batch_equals_exchange_by_exchange(preset_name: str) -> None:
    preset, cycle = load_preset(preset_name), load_cycle("wltc-class3b")
    duration = 300.0
    batched, b1, b2, fault = run_direct(
        preset, cycle, duration, batch=173, on_batch=lambda *a: True
    )
    assert fault is None and b2.has_model_drivetrain
    # The loop as two nodes run it: one advance per module and exchange.
    m1 = ModuleI(preset, cycle, duration)
    m2 = ModuleII(preset, PythonModelDrivetrain(preset))
    assert not m2.has_model_drivetrain
    rows = np.zeros_like(batched)
    rows[:, 0] = np.arange(len(rows)) * 0.01
    feedback = m2.feedback()
    for k in range(len(rows)):
        feedback = m2.advance(m1.advance(feedback))
        rows[k, 1 : 1 + len(m1.SIGNALS)] = m1.sample()
        rows[k, 1 + len(m1.SIGNALS) : len(SIGNALS) - 1] = m2.sample()
    assert batched.tobytes() == rows.tobytes()
    assert b1.energy() == m1.energy() and b2.energy() == m2.energy()
    assert b1.signals() == m1.signals() and b2.signals() == m2.signals()
    assert b2.feedback() == m2.feedback() and (b1.k, b2.k) == (m1.k, m2.k)


def test_bench_path_and_model_path_agree() -> None:
    """A drivetrain behind the protocol (a bench) takes the per-exchange path in run_direct."""
    preset, cycle = load_preset("default"), load_cycle("wltc-class1")
    fast, *_ = run_direct(preset, cycle, 60.0, batch=200, on_batch=lambda *a: True)
    slow, *_ = run_direct(
        preset,
        cycle,
        60.0,
        batch=200,
        on_batch=lambda *a: True,
        drivetrain=PythonModelDrivetrain(preset),
    )
    assert fast.tobytes() == slow.tobytes()


def test_stop_at_a_batch_boundary() -> None:
    preset, cycle = load_preset("default"), load_cycle("wltc-class1")
    seen: list[tuple[int, int]] = []

    def on_batch(start: int, stop: int, data: np.ndarray) -> bool:
        seen.append((start, stop))
        return stop < 250

    data, m1, m2, _ = run_direct(preset, cycle, 60.0, batch=100, on_batch=on_batch)
    assert seen == [(0, 100), (100, 200), (200, 300)]
    assert len(data) == 300 and m1.k == m2.k == 300


@pytest.mark.parametrize("chunks", [[1, 7, 40, 1, 250, 1701], [2000]])
def test_advance_many_equals_advance(chunks: list[int]) -> None:
    """A node that has the peer's values for several exchanges steps them in one call."""
    preset, cycle = load_preset("default"), load_cycle("wltc-class3b")
    n = sum(chunks)
    ref1, ref2 = ModuleI(preset, cycle, n * 0.01), ModuleII(preset)
    demands, feedbacks, rows1, rows2 = [], [], [], []
    fb = ref2.feedback()
    for _ in range(n):
        feedbacks.append((fb.vehicle_speed_mps, fb.motor_power_w))
        d = ref1.advance(fb)
        demands.append((d.wheel_torque_nm, d.brake_force_n))
        rows1.append(ref1.sample().copy())
        fb = ref2.advance(d)
        rows2.append(ref2.sample().copy())
    fb_in, dem_in = np.array(feedbacks), np.array(demands)
    for m2 in (ModuleII(preset), ModuleII(preset, PythonModelDrivetrain(preset))):
        m1 = ModuleI(preset, cycle, n * 0.01)
        out1, out2, got1, got2 = [], [], [], []
        start = 0
        for size in chunks:
            a, b, r1 = m1.advance_many(
                fb_in[start : start + size, 0], fb_in[start : start + size, 1]
            )
            v, p, r2 = m2.advance_many(
                dem_in[start : start + size, 0], dem_in[start : start + size, 1]
            )
            out1.append(np.column_stack([a, b]))
            out2.append(np.column_stack([v, p]))
            got1.append(r1)
            got2.append(r2)
            start += size
        assert np.concatenate(out1).tobytes() == dem_in.tobytes()
        expected_fb = np.vstack([fb_in[1:], [[ref2.y[0], ref2.feedback().motor_power_w]]])
        assert np.concatenate(out2).tobytes() == expected_fb.tobytes()
        assert np.concatenate(got1).tobytes() == np.array(rows1).tobytes()
        assert np.concatenate(got2).tobytes() == np.array(rows2).tobytes()
        assert m1.energy() == ref1.energy() and m2.energy() == ref2.energy()
        assert (m1.k, m2.k) == (ref1.k, ref2.k) == (n, n)
