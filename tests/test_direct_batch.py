"""The compiled batch of the direct coupling is the per-exchange path, to the last bit."""

import numpy as np
import pytest

from link.direct import SIGNALS, run_direct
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
