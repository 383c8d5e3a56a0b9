"""The method registry: every integrator the package runs, written down once.

As SciPy's ``METHODS`` table in ``solve_ivp``, one dict (:data:`REGISTRY`) maps a method's name
to what it is (:class:`Method`): its family, order, where its coefficients come from, which
backends run it (the SciPy reference path, the compiled engine), the compiled engine's stepper
and entry points, its dense-LU size limit and whether the sampled-data loop integrates its
hold intervals with it. Every reader asks it: the scenario's ``[solver]`` table, the sweep,
tune and falsify specs, ``run --method``, the automatic choice, both backends and the
documentation's method table (``docs/methods.md``, checked against this module by a test).
A reader that runs only some methods (a many-run job needs the compiled engine) filters
by a capability (:func:`method_names`), never by a list of its own.

Plain Python, below every other module (no SciPy, no Numba, no project import), so the
scenario schema can read it as well as the engine.

**Adding a method.** An explicit Runge-Kutta pair is tableau data: a subclass of SciPy's
``RungeKutta`` (``C, A, B, E, P, order, error_estimator_order, n_stages``; see
``sim/tsit5.py``) runs on the reference path as it is, and the compiled engine's explicit-pair
stepper reads the same class (``sim/_fast/system.py``); one :class:`Method` entry below makes
every reader accept it. A method of a new kind needs a stepper in ``sim/_fast`` and its entry
points here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from .errors import InputError

#: a dense LU is O(n^3) per step and O(n^2) memory: methods that factor one (Rosenbrock-W,
#: LSODA's BDF) are refused beyond this many states (the explicit pairs scale linearly with n)
MAX_DENSE_STATES = 1000

#: compiled steppers (``sim/_fast``) -> the generated module's function of each entry point
STEPPER_ENTRIES: dict[str, dict[str, str]] = {
    "rk": {  # the explicit pairs (rk_src)
        "new_carry": "new_carry",
        "integrate_carry": "integrate_carry",
    },
    "rosenbrock": {  # Rosenbrock-W (rosenbrock_src)
        "new_carry": "new_carry_rosenbrock",
        "integrate_carry": "rosenbrock_carry",
    },
    "lsoda": {  # Adams/BDF (multistep_src)
        "new_carry": "new_carry_lsoda",
        "integrate_carry": "lsoda_carry",
    },
}
#: steppers whose entry points have a parallel twin (``<name>_par``: loops over subsystems on
#: every core) and the entry points that have one
PARALLEL_ENTRIES: dict[str, tuple[str, ...]] = {"rk": ("integrate_carry",)}

#: the capabilities :func:`method_names` filters by
CAPABILITIES = ("reference", "compiled", "batch", "sampled", "dense_lu")


@dataclass(frozen=True)
class Method:
    """One integrator: what it is and where it runs.

    ``reference``: ``"module:Class"`` of the :class:`scipy.integrate.OdeSolver` the reference
    path drives (None: not there). ``stepper``: the compiled engine's stepper
    (:data:`STEPPER_ENTRIES`; None: not compiled). ``tableau``: where the compiled stepper reads
    its coefficients (``"module:object"``). ``max_states``: largest loop it runs (its dense LU;
    None: no limit). ``sampled``: the sampled-data loop integrates hold intervals with it.
    ``stability``: its stability interval on the negative real axis (``|h lambda|``; None:
    A-stable or unbounded).
    """

    name: str
    family: str
    order: str
    summary: str
    reference: str | None
    stepper: str | None
    tableau: str | None
    max_states: int | None = None
    sampled: bool = False
    stability: float | None = None

    def __post_init__(self) -> None:
        if self.stepper is not None and self.stepper not in STEPPER_ENTRIES:
            raise ValueError(f"{self.name}: unknown stepper {self.stepper!r}")
        if self.reference is None and self.stepper is None:
            raise ValueError(f"{self.name}: no backend runs it")

    @property
    def compiled(self) -> bool:
        """The compiled engine runs it (every compiled stepper also runs a batch)."""
        return self.stepper is not None

    def has(self, capability: str) -> bool:
        """Whether the method has ``capability`` (one of :data:`CAPABILITIES`)."""
        if capability == "reference":
            return self.reference is not None
        if capability in ("compiled", "batch"):
            return self.compiled
        if capability == "sampled":
            return self.sampled
        if capability == "dense_lu":
            return self.max_states is not None
        raise ValueError(f"capability must be one of {', '.join(CAPABILITIES)}, got {capability!r}")

    @property
    def backends(self) -> tuple[str, ...]:
        """``("reference", "compiled")``, or the one of them that runs it."""
        return tuple(b for b in ("reference", "compiled") if self.has(b))


_SCIPY = "scipy.integrate"

#: method name -> :class:`Method`, in the order the documentation lists them
REGISTRY: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "RK23",
            "explicit pair",
            "3(2)",
            "Bogacki-Shampine, FSAL",
            f"{_SCIPY}:RK23",
            "rk",
            f"{_SCIPY}:RK23",
            sampled=True,
            stability=2.5,
        ),
        Method(
            "RK45",
            "explicit pair",
            "5(4)",
            "Dormand-Prince, FSAL",
            f"{_SCIPY}:RK45",
            "rk",
            f"{_SCIPY}:RK45",
            sampled=True,
            stability=3.3,
        ),
        Method(
            "Tsit5",
            "explicit pair",
            "5(4)",
            "Tsitouras 2011, FSAL",
            "resilient_dsc.sim.tsit5:Tsit5",
            "rk",
            "resilient_dsc.sim.tsit5:Tsit5",
            sampled=True,
            stability=3.5,
        ),
        Method(
            "DOP853",
            "explicit pair",
            "8(5,3)",
            "Dormand-Prince 8th order",
            f"{_SCIPY}:DOP853",
            "rk",
            f"{_SCIPY}:DOP853",
            sampled=True,
            stability=6.4,
        ),
        Method(
            "ROS34PW2",
            "Rosenbrock-W",
            "3(2)",
            "Rang-Angermann, L-stable",
            None,
            "rosenbrock",
            "resilient_dsc.sim._fast.rosenbrock:rosenbrock_tableau",
            max_states=MAX_DENSE_STATES,
        ),
        Method(
            "LSODA",
            "multistep",
            "1-12 / 1-5",
            "Adams / BDF, switching",
            f"{_SCIPY}:LSODA",
            "lsoda",
            "resilient_dsc.sim._fast.multistep:multistep_tableau",
            max_states=MAX_DENSE_STATES,
        ),
        Method("Radau", "implicit RK", "5", "Radau IIA", f"{_SCIPY}:Radau", None, None),
        Method("BDF", "multistep", "1-5", "NDF / BDF", f"{_SCIPY}:BDF", None, None),
    )
}


def method_names(*capabilities: str) -> tuple[str, ...]:
    """Names of the methods that have every one of ``capabilities`` (none: all), in
    registry order: ``method_names("batch")`` is what a many-run job accepts."""
    return tuple(m.name for m in REGISTRY.values() if all(m.has(c) for c in capabilities))


def only_on(backend: str) -> tuple[str, ...]:
    """Names of the methods that only ``backend`` (``"reference"`` or ``"compiled"``) runs."""
    other = {"reference": "compiled", "compiled": "reference"}[backend]
    return tuple(n for n in method_names(backend) if n not in method_names(other))


def get_method(name: str) -> Method:
    """The :class:`Method` called ``name`` (a ``ValueError`` naming the known ones)."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"method must be one of {', '.join(REGISTRY)}, got {name!r}") from None


def unknown_method(name, *capabilities: str, what: str = "") -> str | None:
    """Why ``name`` is not a method with ``capabilities`` (None: it is), for a spec reader's
    error: ``must be one of ...[ (what)], got ...``."""
    known = method_names(*capabilities)
    if isinstance(name, str) and name in known:
        return None
    suffix = f" ({what})" if what else ""
    return f"must be one of {', '.join(known)}{suffix}, got {name!r}"


def load_object(ref: str):
    """The object ``"module:attribute"`` names (a registry's class or tableau function)."""
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


def reference_solver(name: str):
    """The :class:`scipy.integrate.OdeSolver` class the reference path runs for ``name``."""
    m = get_method(name)
    if m.reference is None:
        raise InputError(
            f"method: {name} runs on the compiled backend only; the reference path runs "
            f"{', '.join(method_names('reference'))}"
        )
    return load_object(m.reference)


def driver_entry(module, method: str, name: str, parallel: bool = False):
    """The generated engine module's function for entry point ``name`` (``new_carry``,
    ``integrate_carry``) of ``method``: the one method dispatch; ``parallel``:
    its twin whose loops over subsystems run on every core (where the stepper has one)."""
    stepper = get_method(method).stepper
    if stepper is None:
        raise InputError(
            f"method: the compiled backend runs {', '.join(method_names('compiled'))}, got "
            f"{method!r}; use backend='reference' for {method}"
        )
    fn = STEPPER_ENTRIES[stepper][name]
    if parallel and name in PARALLEL_ENTRIES.get(stepper, ()):
        fn += "_par"
    return getattr(module, fn)


def check_dense_size(method: str, n_states: int) -> None:
    """Refuse a run of ``method`` on more states than its dense LU allows (``max_states``)."""
    limit = get_method(method).max_states
    if limit is not None and n_states > limit:
        raise InputError(
            f"method: {method} factors a dense {n_states} x {n_states} matrix per step; it "
            f"runs up to {limit} states: use RK45 or DOP853 for this loop"
        )


def markdown_table() -> str:
    """The registry as the Markdown table of ``docs/methods.md`` (a test keeps them equal)."""
    head = (
        "| method | family | order | what | reference | compiled | batch | sampled loop "
        "| dense LU, states |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )

    def yes(flag: bool) -> str:
        return "yes" if flag else "-"

    rows = [
        f"| {m.name} | {m.family} | {m.order} | {m.summary} | {yes(m.has('reference'))} "
        f"| {yes(m.compiled)} | {yes(m.has('batch'))} | {yes(m.sampled)} "
        f"| {'up to ' + format(m.max_states, ',') if m.max_states else '-'} |"
        for m in REGISTRY.values()
    ]
    return head + "\n".join(rows) + "\n"


__all__ = [
    "CAPABILITIES",
    "MAX_DENSE_STATES",
    "REGISTRY",
    "Method",
    "check_dense_size",
    "driver_entry",
    "get_method",
    "markdown_table",
    "method_names",
    "only_on",
    "reference_solver",
    "unknown_method",
]
