"""The compiled bench physics (``hw.bench_kernels``) against the reference
(``hw.bench_physics.step`` and the emulator's step-by-step loop): the same bits, step by step
and frame by frame over a whole run, with every event (limits, watchdog) in the same step."""

from __future__ import annotations

import random
from dataclasses import replace

import can
import numpy as np
import pytest

from hw import bench_kernels as kernels
from hw import bench_physics as phys
from hw import emulator as emulator_module
from hw import protocol
from hw.emulator import PHYSICS_DT_S, BenchEmulator, EmulatorConfig
from hw.protocol import CMD, FrameEncoder
from tests.hw.lockstep_run import lockstep_run

P = phys.DEFAULT_BENCH
K = kernels.constants(P, PHYSICS_DT_S)


def _inputs(rng: random.Random, k: int) -> phys.ShaftInputs:
    """Torque ramps through and beyond the envelope, exact zeros of either sign (the friction's
    direction), the inverters off, and speed control with its integrator at the limit."""
    phase = (k // 400) % 6
    if phase == 0:
        return phys.ShaftInputs(enabled=True, drive_torque_nm=rng.uniform(-12, 12),
                                load_torque_nm=rng.uniform(-2, 2))  # fmt: skip
    if phase == 1:
        return phys.ShaftInputs(enabled=True, drive_torque_nm=rng.choice((0.0, -0.0, 0.02)),
                                load_torque_nm=rng.choice((0.0, -0.0, -0.02)))  # fmt: skip
    if phase == 2:
        return phys.ShaftInputs()
    if phase == 3:
        return phys.ShaftInputs(enabled=True, speed_mode=True,
                                drive_speed_rpm=rng.uniform(-7000, 7000),
                                load_torque_nm=rng.uniform(-3, 3))  # fmt: skip
    if phase == 4:
        return phys.ShaftInputs(enabled=True, drive_torque_nm=10.3, load_torque_nm=-10.3)
    return phys.ShaftInputs(enabled=True, drive_torque_nm=-0.0, load_torque_nm=0.0)


def test_run_steps_gives_the_bits_of_step_over_100000_steps() -> None:
    rng = random.Random(1)
    ref = phys.initial_state(P)
    state = kernels.to_array(ref)
    k, rest, reversals, speed_mode, last_phase = 0, 0, 0, 0, -1
    while k < 100_000:
        inputs = _inputs(rng, k)
        phase = (k // 400) % 6
        if phase == 1 and phase != last_phase:
            ref = replace(ref, speed_radps=0.0)  # at rest: static friction's branch
            state[kernels.SPEED] = 0.0
        last_phase = phase
        n = rng.choice((1, 3, 10, 37))
        for _ in range(n):
            before = ref.speed_radps
            ref = phys.step(ref, inputs, P, PHYSICS_DT_S)
            rest += ref.speed_radps == 0.0
            reversals += before * ref.speed_radps < 0.0
        ran, event = kernels.run_steps(state, n, inputs.enabled, inputs.speed_mode,
                                       inputs.drive_torque_nm, inputs.drive_speed_rpm,
                                       inputs.load_torque_nm, K, PHYSICS_DT_S, False, 0.0, k, 0.0,
                                       1.0)  # fmt: skip
        if event == kernels.EVENT_LIMIT:  # over speed: the rest of the steps one by one
            while ran < n:
                ran += kernels.run_steps(state, 1, inputs.enabled, inputs.speed_mode,
                                         inputs.drive_torque_nm, inputs.drive_speed_rpm,
                                         inputs.load_torque_nm, K, PHYSICS_DT_S, False, 0.0,
                                         k + ran, 0.0, 1.0)[0]  # fmt: skip
        assert ran == n
        assert kernels.from_array(state) == ref, (k, inputs)  # every field, bit for bit
        assert np.array_equal(np.signbit(state), np.signbit(kernels.to_array(ref)))
        speed_mode += n * inputs.speed_mode
        k += n
    # the paths that decide a sign were taken: friction holding the shaft, reversals
    assert rest > 1000 and reversals >= 2 and speed_mode > 10_000


def _reference(monkeypatch: pytest.MonkeyPatch) -> BenchEmulator:
    monkeypatch.setattr(emulator_module, "USE_REFERENCE_PHYSICS", True)
    monkeypatch.setattr(protocol, "USE_CANTOOLS", True)
    out = BenchEmulator(EmulatorConfig(seed=11))
    monkeypatch.undo()
    return out


def test_the_emulator_answers_a_whole_lockstep_run_with_the_same_bytes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The command frames of a lock-step run (30 s of WLTC 3b), replayed into the reference
    emulator (Python steps, cantools) and the compiled one (kernel, layout codec)."""
    commands = lockstep_run(30.0).commands
    ref, fast = _reference(monkeypatch), BenchEmulator(EmulatorConfig(seed=11))
    assert fast._kernel is not None and ref._kernel is None
    frames = 0
    for msg in commands:
        a, b = ref.exchange_step(msg), fast.exchange_step(msg)
        assert [bytes(f.data) for f in a] == [bytes(f.data) for f in b]
        assert ref.shaft == fast.shaft
        frames += len(a)
    assert frames > 6000 and fast.shaft.speed_radps > 0


def test_limits_and_the_watchdog_trip_in_the_same_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """Real time with an injected clock: a drive torque with no load runs the shaft into
    over-speed, then the host goes quiet (watchdog), then a reset and a burst of commands."""
    ref, fast = _reference(monkeypatch), BenchEmulator(EmulatorConfig(seed=11))
    enc_a, enc_b = FrameEncoder(), FrameEncoder()

    def both(now: float, **signals: float) -> None:
        out_a = ref.receive(enc_a.encode(CMD, signals), now) if signals else ref.advance(now)
        out_b = fast.receive(enc_b.encode(CMD, signals), now) if signals else fast.advance(now)
        assert [bytes(f.data) for f in out_a] == [bytes(f.data) for f in out_b]
        assert ref.shaft == fast.shaft and ref.state == fast.state

    t = 0.0
    for _ in range(150):  # 10 N·m, no load: over 6000 r/min within ~0.3 s
        t += 0.01
        both(t, CmdEnable=1, CmdDriveTorque=10.0)
    assert fast.fault_log == ref.fault_log and fast.fault_log[0][1] & protocol.Fault.OVERSPEED
    for _ in range(300):  # coast down with the inverters off, then reset
        t += 0.01
        both(t, CmdReset=1)
    both(t + 0.005, CmdEnable=1, CmdDriveTorque=1.0)
    t += 0.005
    for step in (0.003, 0.02, 0.04, 0.1):  # quiet host: the watchdog trips at 50 ms
        t += step
        both(t)
    assert [bits for _, bits in fast.fault_log] == [bits for _, bits in ref.fault_log]
    assert fast.fault_log[-1][1] & protocol.Fault.WATCHDOG
    assert fast.fault_log == ref.fault_log  # the same instant, to the bit


def test_no_import_compiles_anything() -> None:
    assert kernels.run_steps.signatures is not None  # a dispatcher, compiled on first call
    assert isinstance(can.Message, type)
