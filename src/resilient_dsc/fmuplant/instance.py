"""One loaded plant FMU: instantiate, initialise, and the few FMI 2.0 calls a run makes.

FMPy loads the binary and binds its functions (``FMU2Model`` / ``FMU2Slave``); the calls of
a right-hand-side evaluation then go to the C functions directly through ctypes with
preallocated buffers (``fmi2SetTime``, ``fmi2SetContinuousStates``, ``fmi2GetReal``,
``fmi2SetReal``, ``fmi2GetDerivatives``; ``fmi2DoStep`` for co-simulation), skipping FMPy's
per-call wrapper. Every status above ``fmi2Warning`` raises :class:`FmuError` carrying the
FMU's own last log message; the run that called it ends as ``failed`` with that message.

Each process extracts an FMU once (a temporary folder, removed at exit) and each run
instantiates its own instance, so Dask workers and threads never share one.
"""

from __future__ import annotations

import atexit
import ctypes
import os
import shutil
import tempfile
import threading
from ctypes import POINTER, byref, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

import numpy as np

from .spec import FmuPlantSpec

STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}
_DP = POINTER(c_double)
_UP = POINTER(c_uint)


class FmuError(ValueError):
    """An FMI call that failed; ``str(err)`` names the call, the time and the FMU's message."""


_extracted: dict[tuple, str] = {}
_lock = threading.Lock()


def extracted(path: str) -> str:
    """The folder ``path`` is extracted to in this process (once per file version)."""
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size)
    with _lock:
        folder = _extracted.get(key)
        if folder is None:
            from fmpy import extract

            folder = tempfile.mkdtemp(prefix="rdsc-fmuplant-")
            extract(path, folder)
            atexit.register(shutil.rmtree, folder, True)
            _extracted[key] = folder
    return folder


class FmuInstance:
    """An initialised instance of ``spec``'s FMU (its interface), ready at ``t0``.

    Parameters
    ----------
    spec : FmuPlantSpec
    start : sequence of (name, value, value reference)
        Start values set before initialization (default: ``spec.start``).
    t0 : float
        Start time.
    tolerance : float, optional
        Passed to ``fmi2SetupExperiment`` (co-simulation FMUs may use it).
    """

    def __init__(self, spec: FmuPlantSpec, start=None, t0: float = 0.0, tolerance=None):
        from fmpy.fmi2 import (
            FMU2Model,
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.spec = spec
        self._component = None
        self.cs = spec.interface == "co_simulation"
        self.messages: list[str] = []
        self.time = float(t0)
        folder = extracted(spec.path)
        cls = FMU2Slave if self.cs else FMU2Model
        try:
            self._fmu = cls(
                guid=spec.guid,
                unzipDirectory=folder,
                modelIdentifier=spec.model_identifier,
                instanceName="plant",
            )
        except Exception as exc:  # noqa: BLE001 - the binary would not load
            raise FmuError(f"{spec.name}: cannot load the binary: {exc}") from None
        cb = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)  # kept alive with the instance
        cb.logger = self._logger
        from fmpy import calloc, free

        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))  # formats the FMU's printf-style messages
        except Exception:  # noqa: BLE001, S110 - unformatted messages then
            pass
        self._callbacks = cb
        try:
            self._fmu.instantiate(callbacks=cb)
        except Exception:  # noqa: BLE001
            raise FmuError(self._text("fmi2Instantiate", "returned NULL")) from None
        self._component = self._fmu.component
        self._bind()
        self._check(
            "fmi2SetupExperiment",
            self._fmu.dll.fmi2SetupExperiment(
                self._component,
                int(tolerance is not None),
                c_double(tolerance or 0.0),
                c_double(self.time),
                0,
                c_double(0.0),
            ),
        )
        self._check("fmi2EnterInitializationMode", self._enter_init(self._component))
        start = spec.start if start is None else start
        if start:
            vr = (c_uint * len(start))(*[s[2] for s in start])
            val = (c_double * len(start))(*[s[1] for s in start])
            self._check("fmi2SetReal", self._set_real(self._component, vr, len(start), val))
        self._check("fmi2ExitInitializationMode", self._exit_init(self._component))
        self.nx = 0 if self.cs else spec.n_states
        N = len(spec.inputs)
        self._uvr = np.asarray(spec.input_vrs, dtype=np.uint32)
        self._ovr = np.asarray(spec.output_vrs, dtype=np.uint32)
        self._u = np.zeros(N)
        self._o = np.zeros(N)
        self._x = np.zeros(max(self.nx, 1))
        self._dx = np.zeros(max(self.nx, 1))
        self._p = {
            name: a.ctypes.data_as(_UP if a.dtype == np.uint32 else _DP)
            for name, a in (
                ("uvr", self._uvr),
                ("ovr", self._ovr),
                ("u", self._u),
                ("o", self._o),
                ("x", self._x),
                ("dx", self._dx),
            )
        }
        self.N = N
        if not self.cs:
            self._discrete_states()
            self._check(
                "fmi2EnterContinuousTimeMode",
                self._fmu.dll.fmi2EnterContinuousTimeMode(self._component),
            )
            self._check(
                "fmi2GetContinuousStates",
                self._fmu.dll.fmi2GetContinuousStates(self._component, self._p["x"], self.nx),
            )
            self.x0 = self._x[: self.nx].copy()
        else:
            self.x0 = np.zeros(0)

    # ------------------------------------------------------------------ plumbing
    def _bind(self) -> None:
        dll = self._fmu.dll
        sigs = {
            "fmi2SetupExperiment": (c_void_p, c_int, c_double, c_double, c_int, c_double),
            "fmi2EnterInitializationMode": (c_void_p,),
            "fmi2ExitInitializationMode": (c_void_p,),
            "fmi2GetReal": (c_void_p, _UP, c_size_t, _DP),
            "fmi2SetReal": (c_void_p, _UP, c_size_t, _DP),
        }
        if self.cs:
            sigs["fmi2DoStep"] = (c_void_p, c_double, c_double, c_int)
        else:
            sigs.update(
                {
                    "fmi2SetTime": (c_void_p, c_double),
                    "fmi2SetContinuousStates": (c_void_p, _DP, c_size_t),
                    "fmi2GetContinuousStates": (c_void_p, _DP, c_size_t),
                    "fmi2GetDerivatives": (c_void_p, _DP, c_size_t),
                    "fmi2EnterContinuousTimeMode": (c_void_p,),
                    "fmi2EnterEventMode": (c_void_p,),
                }
            )
        for name, args in sigs.items():
            f = getattr(dll, name)
            f.argtypes, f.restype = list(args), c_int
        self._get_real, self._set_real = dll.fmi2GetReal, dll.fmi2SetReal
        self._enter_init = dll.fmi2EnterInitializationMode
        self._exit_init = dll.fmi2ExitInitializationMode
        if self.cs:
            self._do_step = dll.fmi2DoStep
        else:
            self._set_time = dll.fmi2SetTime
            self._set_states = dll.fmi2SetContinuousStates
            self._get_derivs = dll.fmi2GetDerivatives

    def _discrete_states(self) -> None:
        from fmpy.fmi2 import fmi2EventInfo

        info = fmi2EventInfo()
        f = self._fmu.dll.fmi2NewDiscreteStates
        f.argtypes, f.restype = [c_void_p, POINTER(fmi2EventInfo)], c_int
        for _ in range(100):
            self._check("fmi2NewDiscreteStates", f(self._component, byref(info)))
            if not info.newDiscreteStatesNeeded:
                break
        if info.terminateSimulation:
            raise FmuError(self._text("fmi2NewDiscreteStates", "asked to terminate"))
        if info.nextEventTimeDefined:
            raise FmuError(
                self._text(
                    "fmi2NewDiscreteStates",
                    f"schedules a time event at t = {info.nextEventTime:g}; time events are not "
                    'handled on the model_exchange path (use interface = "co_simulation")',
                )
            )

    def _log(self, env, instance, status, category, message) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        self.messages.append(f"[{STATUS.get(status, status)}] {cat}: {text}".strip())
        del self.messages[:-20]

    def _text(self, call: str, what: str) -> str:
        last = next((m for m in reversed(self.messages) if m), None)
        log = f"; the FMU says: {last}" if last else " (the FMU logged nothing)"
        return f"{self.spec.name}: {call} {what} at t = {self.time:.6g} s{log}"

    def _check(self, call: str, status: int) -> None:
        if status > 1:
            raise FmuError(self._text(call, f"returned {STATUS.get(status, status)}"))

    # ------------------------------------------------------------------ a run's calls
    def outputs_at(self, t: float, x) -> list[float]:
        """Model exchange: the outputs ``x_{i,1}`` at time ``t`` and state ``x``."""
        self.time = t
        c, p = self._component, self._p
        self._check("fmi2SetTime", self._set_time(c, t))
        self._x[: self.nx] = x
        self._check("fmi2SetContinuousStates", self._set_states(c, p["x"], self.nx))
        self._check("fmi2GetReal", self._get_real(c, p["ovr"], self.N, p["o"]))
        return self._o.tolist()

    def derivatives(self, u) -> np.ndarray:
        """Model exchange: ``dx/dt`` at the time and state of the last :meth:`outputs_at`,
        with inputs ``u`` (a copy)."""
        c, p = self._component, self._p
        self._u[:] = u
        self._check("fmi2SetReal", self._set_real(c, p["uvr"], self.N, p["u"]))
        self._check("fmi2GetDerivatives", self._get_derivs(c, p["dx"], self.nx))
        return self._dx[: self.nx].copy()

    def outputs(self) -> list[float]:
        """Co-simulation: the outputs at the current communication point."""
        c, p = self._component, self._p
        self._check("fmi2GetReal", self._get_real(c, p["ovr"], self.N, p["o"]))
        return self._o.tolist()

    def do_step(self, u, h: float) -> None:
        """Co-simulation: hold inputs ``u`` and advance by ``h``."""
        c, p = self._component, self._p
        self._u[:] = u
        self._check("fmi2SetReal", self._set_real(c, p["uvr"], self.N, p["u"]))
        self._check("fmi2DoStep", self._do_step(c, self.time, h, 1))
        self.time += h

    def close(self) -> None:
        """Terminate and free the instance (errors ignored: the run is over)."""
        comp, self._component = self._component, None
        if comp is None:
            return
        try:
            self._fmu.dll.fmi2Terminate(ctypes.c_void_p(comp))
            self._fmu.dll.fmi2FreeInstance(ctypes.c_void_p(comp))
        except Exception:  # noqa: BLE001, S110
            pass

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def fmu_folder(spec: FmuPlantSpec) -> Path:
    """Where this process extracted ``spec``'s FMU (for diagnostics)."""
    return Path(extracted(spec.path))
