"""One Module II stepper for any drivetrain: the model gives the same answers as ModuleII
itself; a drivetrain fault aborts the run in plain words; closing is safe and idempotent."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from link.coupling.steppers import ModuleIIStepper, build_stepper
from link.coupling.stepping import INITIAL_INCOMING, from_values, to_values
from link.plan.request import RunRequest
from link.plan.runplan import RunPlan, resolve
from link.protocol.wire import Role
from sim.coupling import DrivetrainCommand, DrivetrainState, TorqueDemand, VehicleFeedback
from sim.errors import BenchError, RunAbortedError
from sim.modules import ModelDrivetrain, ModuleII


def _plan() -> RunPlan:
    return resolve(RunRequest(config="A2", duration_s=2.0), lambda n: f"x-{n}").plan


def test_coupling_values_round_trip_by_receiver() -> None:
    d = TorqueDemand(wheel_torque_nm=120.5, brake_force_n=3.0)
    f = VehicleFeedback(vehicle_speed_mps=4.25, motor_power_w=-800.0)
    assert from_values(Role.II, *to_values(d)) == d
    assert from_values(Role.I, *to_values(f)) == f
    assert INITIAL_INCOMING[Role.I] == VehicleFeedback(0.0, 0.0)


def test_model_stepper_is_module_ii_exactly() -> None:
    plan = _plan()
    stepper = build_stepper(Role.II, plan)
    reference = ModuleII(plan.preset, ModelDrivetrain(plan.preset))
    assert stepper.initial_output() == reference.feedback()
    for k in range(50):
        demand = TorqueDemand(wheel_torque_nm=400.0 * (k < 30), brake_force_n=0.0)
        assert stepper.step(demand) == reference.advance(demand)
    assert stepper.signals() == reference.signals()
    assert stepper.health() is None  # a model has no hardware health


class _FailingDrivetrain:
    """A drivetrain that faults on its third exchange, as a bench whose bus goes off."""

    def __init__(self, plan: RunPlan) -> None:
        self.model = ModelDrivetrain(plan.preset)
        self.calls = 0
        self.closed = 0

    def exchange(self, command: DrivetrainCommand) -> DrivetrainState:
        self.calls += 1
        if self.calls == 3:
            raise BenchError("no status frame for 200 ms")
        return self.model.exchange(command)

    def close(self) -> None:
        self.closed += 1


def test_a_drivetrain_fault_aborts_in_plain_words_and_close_is_idempotent() -> None:
    plan = _plan()
    dt = _FailingDrivetrain(plan)
    health_calls: list[int] = []

    def health() -> dict[str, Any]:
        health_calls.append(dt.closed)
        return {"closed": dt.closed}

    extra_closed: list[bool] = []
    stepper = ModuleIIStepper(
        plan,
        dt,
        extra_signals=lambda: {"bench_x": 1.0},
        extra_columns=("bench_x", "bench_y"),
        health=health,
        on_close=lambda: extra_closed.append(True),
    )
    assert stepper.columns[-2:] == ("bench_x", "bench_y")
    demand = TorqueDemand(100.0, 0.0)
    stepper.step(demand)
    row = stepper.signals()
    assert row["bench_x"] == 1.0 and np.isnan(row["bench_y"])  # not measured yet: NaN
    # A block (virtual time) goes exchange by exchange through the drivetrain, rows and all.
    _, _, rows = stepper.step_block(np.array([100.0]), np.array([0.0]))
    assert dt.calls == 2 and rows.shape == (1, len(stepper.columns)) and rows[0, -2] == 1.0
    with pytest.raises(RunAbortedError, match=r"zero torque.*no status frame for 200 ms"):
        stepper.step(demand)
    stepper.close()
    stepper.close()
    assert dt.closed == 1 and extra_closed == [True]
    assert stepper.health() == {"closed": 1}  # the health taken after the close, kept


def test_a_node_with_its_own_can_adapter_refuses_an_accelerated_plan() -> None:
    from hw.bus import BusSpec
    from link.coupling.bench import BenchOptions
    from sim.errors import ConfigError

    plan = resolve(RunRequest(config="B2", duration_s=1.0, mode="accelerated"), lambda n: "r1").plan
    site = BenchOptions(bus=BusSpec(interface="pcan", channel="PCAN_USBBUS1"))
    with pytest.raises(ConfigError, match=r"PCAN_USBBUS1.*real time only"):
        build_stepper(Role.II, plan, bench=site)


def test_a_bench_plans_warm_up_loads_the_kernels_a_bench_exchange_calls() -> None:
    """A bench run's Module II goes through the kernels for a drivetrain that is not the model
    (road load, vehicle step), not the model's one compiled exchange: the node's warm-up before
    READY must drive those, or the first real-time exchange loads them and runs 0.4 s late."""
    from sim import kernels

    plan = resolve(RunRequest(config="B1", duration_s=2.0), lambda n: f"x-{n}").plan
    assert plan.drivetrain == "bench"
    warm = build_stepper(Role.II, plan, warmup=True)
    assert isinstance(warm, ModuleIIStepper) and not warm.module.has_model_drivetrain
    warm.step(INITIAL_INCOMING[Role.II])
    assert kernels.road_load.signatures and kernels.vehicle_advance.signatures
    model = build_stepper(Role.II, _plan(), warmup=True)
    assert isinstance(model, ModuleIIStepper) and model.module.has_model_drivetrain
