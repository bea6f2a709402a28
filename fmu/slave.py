"""One FMU instance stepped at the exchange period: set inputs, ``doStep``, get outputs.

Every FMI call is checked: a status of error or fatal, an exception FMPy raises, a NaN or
infinite output, or (real time) a step that took longer than its budget each become one
``FmuError`` naming the FMU, the call and the time. Time is ``k · EXCHANGE_DT`` from the
integer exchange count, never a running sum.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from collections.abc import Sequence
from typing import Any

from fmu.model import Binding
from sim.errors import FmuError
from sim.units import EXCHANGE_DT


class FmuSlave:
    """An instantiated, initialised co-simulation FMU (FMI 2.0 or 3.0)."""

    def __init__(self, binding: Binding, instance: str, *, budget_s: float | None = None) -> None:
        self.binding = binding
        self.name = f"FMU {binding.info.model_name} ({binding.info.path.name})"
        self.k = 0
        self.budget_s = budget_s
        """Real time: longest a doStep may take [s]; None: unchecked (virtual time)."""
        self.worst_step_s = 0.0
        self._fmu: Any = None
        self._dir = tempfile.mkdtemp(prefix="xilbench-fmu-")
        self._in = [vr for _, vr in binding.inputs]
        self._out = [vr for _, vr in (*binding.outputs, *binding.signals, *binding.record)]
        self._closed = False
        try:
            self._open(instance)
        except BaseException:
            self.close()
            raise

    def _open(self, instance: str) -> None:
        from fmpy import extract

        info = self.binding.info
        self._call("extract", lambda: extract(str(info.path), self._dir))
        v3 = info.fmi_version == "3.0"
        if v3:
            from fmpy.fmi3 import FMU3Slave as Slave
        else:
            from fmpy.fmi2 import FMU2Slave as Slave
        fmu = Slave(
            guid=info.guid,
            unzipDirectory=self._dir,
            modelIdentifier=info.model_identifier,
            instanceName=instance,
        )
        self._fmu = fmu
        self._call("instantiate", fmu.instantiate)
        self._get = fmu.getFloat64 if v3 else fmu.getReal
        self._set = fmu.setFloat64 if v3 else fmu.setReal
        if v3:
            self._call(
                "enterInitializationMode", lambda: fmu.enterInitializationMode(startTime=0.0)
            )
        else:
            self._call("setupExperiment", lambda: fmu.setupExperiment(startTime=0.0))
            self._call("enterInitializationMode", fmu.enterInitializationMode)
        params = self.binding.parameters
        if params:
            refs, values = [r for r, _ in params], [v for _, v in params]
            self._call("set parameters", lambda: self._set(refs, values))
        self._call("exitInitializationMode", fmu.exitInitializationMode)
        self._v3 = v3

    def _call(self, what: str, fn: Any) -> Any:
        try:
            return fn()
        except Exception as err:  # FMPy's FMICallException, or its own "Failed to ..."
            raise FmuError(f"{self.name}: {what} failed at t = {self.time_s:.2f} s: {err}") from err

    @property
    def time_s(self) -> float:
        return self.k * EXCHANGE_DT

    def read(self) -> list[float]:
        """The bound outputs, signals and recorded variables now (``Binding`` order)."""
        values = self._call("get outputs", lambda: self._get(self._out))
        self._check(values, "get outputs")
        return values

    def step(self, inputs: Sequence[float]) -> list[float]:
        """One exchange: inputs (``Binding.inputs`` order) held over [t, t + 10 ms]."""
        t = self.time_s
        self._call("set inputs", lambda: self._set(self._in, list(inputs)))
        start = time.perf_counter()
        result = self._call("doStep", lambda: self._fmu.doStep(t, EXCHANGE_DT))
        took = time.perf_counter() - start
        self.worst_step_s = max(self.worst_step_s, took)
        if self._v3 and result[1]:  # terminateSimulation
            raise FmuError(f"{self.name}: doStep at t = {t:.2f} s asked to end the simulation")
        if self.budget_s is not None and took > self.budget_s:
            raise FmuError(
                f"{self.name}: doStep at t = {t:.2f} s took {took * 1e3:.1f} ms, past its "
                f"real-time budget of {self.budget_s * 1e3:.1f} ms"
            )
        self.k += 1
        return self.read()

    def _check(self, values: Sequence[float], what: str) -> None:
        for (name, _), value in zip(
            (*self.binding.outputs, *self.binding.signals, *self.binding.record),
            values,
            strict=True,
        ):
            if not math.isfinite(value):
                raise FmuError(
                    f"{self.name}: {what} at t = {self.time_s:.2f} s: {name} is {value} "
                    "(not a finite number)"
                )

    def close(self) -> None:
        """Terminate and free the instance (once), and remove its unpacked files."""
        if self._closed:
            return
        self._closed = True
        fmu, self._fmu = self._fmu, None
        try:
            if fmu is not None and getattr(fmu, "component", None):
                try:
                    fmu.terminate()
                except Exception:  # an instance in error may refuse to terminate: free it
                    pass
                fmu.freeInstance()  # unloads the library too
            elif fmu is not None and getattr(fmu, "dll", None) is not None:
                fmu.freeLibrary()
        except Exception:  # nothing more can be done for a broken instance
            pass
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)
