"""The FMU path's cost: A1 with both modules as FMUs of the project's own models (C FMUs,
``tests/fmu``) over the full WLTC class 3b, against built-in A1 in the same run (goal: the FMU
run ≥ 100× real time), and the per-exchange cost of the FMI calls.

Per call: one exchange of the Module II FMU (set inputs, ``doStep``, get outputs) through
FMPy's own wrappers (``setReal``/``doStep``/``getReal``) and through ``fmu.slave.FmuSlave``
(FMPy's ctypes functions on arrays made once), and the model work alone (the built-in Module II
kernel for the same exchange), so the FMI overhead is the difference.

    uv run python benchmarks/bench_fmu.py [--repeat 3] [--duration S] [--calls N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fmu.model import load_bound  # noqa: E402
from fmu.roles import module_columns  # noqa: E402
from fmu.slave import FmuSlave  # noqa: E402
from link.run import RunRequest, execute_run  # noqa: E402
from sim.coupling import TorqueDemand  # noqa: E402
from sim.cycles import load_cycle  # noqa: E402
from sim.modules import ModuleII  # noqa: E402
from sim.presets import load_preset  # noqa: E402
from store import load_run  # noqa: E402
from tests.fmu import models  # noqa: E402
from tests.fmu.module_i_c import MODULE_I_MAPPING, module_i_fmu  # noqa: E402


def build(d: Path) -> dict[str, Path]:
    preset = load_preset("default")
    m2 = models.module_ii_fmu(d, preset)
    m1 = module_i_fmu(d, preset, load_cycle("wltc-class3b"))
    return {
        "I": models.write_mapping(d / "module_i.toml", MODULE_I_MAPPING, m1),
        "II": models.write_mapping(d / "module_ii.toml", models.MODULE_II_MAPPING, m2),
    }


def a1(runs: Path, duration: float | None, fmus: dict[str, Path]) -> tuple[float, float]:
    """(wall seconds of the loop, real-time factor) from run.json."""
    req = RunRequest(config="A1", duration_s=duration, runs_dir=runs, fmus=fmus)
    meta = load_run(execute_run(req, None, None)).meta
    return float(meta["wall_time_s"]), float(meta["realtime_factor"])


def per_call(mapping: Path, n: int) -> dict[str, float]:
    """µs per exchange: FMPy's wrappers, FmuSlave, the built-in kernel alone."""
    binding = load_bound(mapping, "II", module_columns("II"))
    out: dict[str, float] = {}
    slave = FmuSlave(binding, "bench")
    try:
        t0 = time.perf_counter()
        for _ in range(n):
            slave.step((800.0, 0.0))
        out["fmu.slave.FmuSlave.step"] = (time.perf_counter() - t0) / n * 1e6
        fmu, ins = slave._fmu, list(slave._in)
        outs = list(slave._out)
        t0 = time.perf_counter()
        for k in range(n):
            fmu.setReal(ins, [800.0, 0.0])
            fmu.doStep(k * 0.01, 0.01)
            fmu.getReal(outs)
        out["FMPy setReal+doStep+getReal"] = (time.perf_counter() - t0) / n * 1e6
    finally:
        slave.close()
    m2 = ModuleII(load_preset("default"))
    demand = TorqueDemand(800.0, 0.0)
    m2.advance(demand)
    t0 = time.perf_counter()
    for _ in range(n):
        m2.advance(demand)
    out["built-in ModuleII.advance (model work + numba call)"] = (
        (time.perf_counter() - t0) / n * 1e6
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="default: the whole cycle")
    ap.add_argument("--calls", type=int, default=50_000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-fmu-") as tmp:
        d = Path(tmp)
        fmus = build(d)
        a1(d / "warm", 10.0, {})  # load the compiled kernels once, outside the timing
        a1(d / "warm", 10.0, fmus)
        built, fmu = [], []
        for _ in range(args.repeat):  # interleaved: a loaded machine slows both alike
            built.append(a1(d / "runs", args.duration, {}))
            fmu.append(a1(d / "runs", args.duration, fmus))
        wall_b = statistics.median(w for w, _ in built)
        wall_f = statistics.median(w for w, _ in fmu)
        rtf_f = statistics.median(r for _, r in fmu)
        rtf_b = statistics.median(r for _, r in built)
        print(f"A1 built-in:        {wall_b:7.2f} s loop, {rtf_b:7.0f}x real time")
        print(f"A1 both as C FMUs:  {wall_f:7.2f} s loop, {rtf_f:7.0f}x real time "
              f"(goal >= 100x: {'met' if rtf_f >= 100 else 'NOT met'})")  # fmt: skip
        print(f"ratio FMU / built-in wall: {wall_f / wall_b:.1f}")
        for what, us in per_call(fmus["II"], args.calls).items():
            print(f"per exchange, {what}: {us:.2f} us")


if __name__ == "__main__":
    main()
