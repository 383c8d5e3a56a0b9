"""A requirement: one STL formula, parsed once, asked for the robustness of a run.

Every verdict of the project goes through :class:`Requirement` (``run --requirement``,
``falsify``'s ``[violation] stl``, ``tune``'s ``[constraints] stl``, the sweep's
``requirement``), so they cannot disagree. The shorthands ``stable_bound = b`` and
``max_abs_u = c`` are formulas too (:func:`shorthand`)::

    stable_bound = b   <=>   always[T-5:T](abs(x1_1) < b and ... and abs(xN_1) < b)
    max_abs_u = c      <=>   always(abs(u1) <= c and ... and abs(uN) <= c)

A run meets the requirement iff its robustness is >= 0; a run that did not reach the
horizon (diverged, non-finite, integrator failure) meets none: its robustness is -inf.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .robust import robustness_at_start
from .syntax import (
    And,
    Arith,
    Const,
    Not,
    Num,
    Or,
    Pred,
    Sig,
    Temporal,
    parse,
    signals_of,
)

ULTIMATE_WINDOW = 5.0  #: the shorthand's window (SimulationResult.summary's ultimate bound)
_X1 = re.compile(r"^x([1-9]\d*)_1$")
_U = re.compile(r"^u([1-9]\d*)$")


@dataclass(frozen=True)
class Requirement:
    """An STL formula over a run's signals (see :mod:`resilient_dsc.requirements`).

    Attributes
    ----------
    text : str
        The formula as written.
    node : object
        Its parsed form (frozen dataclasses of :mod:`.syntax`).
    """

    text: str
    node: object

    @property
    def signals(self) -> tuple[str, ...]:
        """Names the formula reads (``t`` excluded), in order of first use."""
        return tuple(n for n in signals_of(self.node) if n != "t")

    @property
    def from_metrics(self) -> bool:
        """True when the per-subsystem metrics of a batch run suffice (the compiled kernel's
        ultimate bound and peak |u|): no trajectory has to be stored."""
        return _fragment(self.node) is not None

    def check_signals(self, available: Iterable[str], where: str = "requirement") -> None:
        """Raise InputError naming the first signal of the formula the run does not have."""
        have = set(available) | {"t"}
        for name, pos in signals_of(self.node).items():
            if name not in have:
                listed = ", ".join(_abbrev(have - {"t"}))
                raise InputError(
                    f"{where}: no signal {name!r} in this run (column {pos + 1} of "
                    f"{self.text!r}); it has {listed}"
                )

    def of_arrays(self, t: np.ndarray, signals: Mapping[str, np.ndarray], T: float) -> float:
        """Robustness of the formula on sampled signals (``T``: the horizon)."""
        return robustness_at_start(self.node, np.asarray(t, dtype=float), signals, float(T))

    def of_result(self, result) -> float:
        """Robustness of a :class:`~resilient_dsc.sim.SimulationResult` (-inf if unfinished)."""
        self.check_signals(result.signals)
        if not result.ok:
            return -math.inf
        return self.of_arrays(result.t, result.signals, float(result.t[-1]))

    def of_metrics(self, subsystems: Sequence[Mapping]) -> float:
        """Robustness from per-subsystem metric rows (``ultimate_bound``, ``max_abs_u``); only
        for formulas with :attr:`from_metrics` (exact: ``b - max|x| = min(b - |x|)``)."""
        frag = _fragment(self.node)
        if frag is None:
            raise ValueError(f"requirement {self.text!r} needs trajectories, not metrics")
        return _eval_fragment(frag, subsystems)

    def of_run(self, run: Mapping) -> float:
        """Robustness of a :func:`~resilient_dsc.sim.batch.simulate_batch` run dict: from its
        metrics, or from its ``"result"`` (runs with trajectories)."""
        if run.get("result") is not None:
            return self.of_result(run["result"])
        if run["status"] != "ok":
            return -math.inf
        self.check_signals(_metric_names(len(run["subsystems"])))
        return self.of_metrics(run["subsystems"])

    def check_for(self, names: Iterable[str], where: str = "requirement") -> Requirement:
        """``self`` after :meth:`check_signals` (for chaining at spec-reading time)."""
        self.check_signals(names, where)
        return self

    def __and__(self, other: Requirement) -> Requirement:
        return Requirement(f"({self.text}) and ({other.text})", And((self.node, other.node)))


def parse_requirement(text: str) -> Requirement:
    """Parse an STL formula (raises InputError, one line, naming the column)."""
    return Requirement(text.strip(), parse(text))


def shorthand(N: int, stable_bound: float | None, max_abs_u: float | None = None):
    """The formula of the shorthands (None when neither is given)."""
    parts = []
    if stable_bound is not None:
        body = " and ".join(f"abs(x{i}_1) < {stable_bound!r}" for i in range(1, N + 1))
        parts.append(f"always[T-{ULTIMATE_WINDOW:g}:T]({body})")
    if max_abs_u is not None:
        body = " and ".join(f"abs(u{i}) <= {max_abs_u!r}" for i in range(1, N + 1))
        parts.append(f"always({body})")
    if not parts:
        return None
    return parse_requirement(" and ".join(parts))


def combine(*reqs: Requirement | None) -> Requirement | None:
    """The conjunction of the given requirements (None entries skipped)."""
    given = [r for r in reqs if r is not None]
    if not given:
        return None
    out = given[0]
    for r in given[1:]:
        out = out & r
    return out


def satisfied(rho: float | None) -> bool:
    return rho is not None and rho >= 0


def loop_signal_names(orders: Sequence[int], kinds: Sequence[str]) -> list[str]:
    """The signals a closed loop of subsystems of ``orders`` and controller ``kinds`` has."""
    out: list[str] = []
    for i, (n, kind) in enumerate(zip(orders, kinds, strict=True), 1):
        out += [f"x{i}_{j}" for j in range(1, n + 1)]
        out += [f"xhat{i}_{j}" for j in range(1, n + 1)]
        if kind != "domination":
            out += [f"nubar{i}_{j}" for j in range(2, n + 1)] + [f"Pihat{i}"]
        out += [f"u{i}", f"y{i}", f"phi{i}"]
    return out


def _metric_names(N: int) -> list[str]:
    return [f"x{i}_1" for i in range(1, N + 1)] + [f"u{i}" for i in range(1, N + 1)]


def _abbrev(names: set[str]) -> list[str]:
    ordered = sorted(names, key=lambda s: (len(s), s))
    return ordered[:12] + (["..."] if len(ordered) > 12 else [])


# ----------------------------------------------------------------------------- fragments
# A fragment is what the compiled batch already reduces while it samples the grid:
# ("ub", i, c): always[T-5:T](|x_{i,1}| < c) = c - ultimate_bound_i;
# ("u", i, c): always(|u_i| <= c) = c - max_abs_u_i; and "and"/"or"/"not"/"const" of them.


def _fragment(node):
    if isinstance(node, Const):
        return ("const", math.inf if node.value else -math.inf)
    if isinstance(node, Not):
        f = _fragment(node.arg)
        return None if f is None else ("not", f)
    if isinstance(node, And | Or):
        fs = [_fragment(a) for a in node.args]
        if any(f is None for f in fs):
            return None
        return ("and" if isinstance(node, And) else "or", tuple(fs))
    if isinstance(node, Temporal) and node.op == "always":
        return _always_fragment(node.interval, node.arg)
    return None


def _always_fragment(iv, body):
    if isinstance(body, And):  # always distributes over and
        fs = [_always_fragment(iv, a) for a in body.args]
        return None if any(f is None for f in fs) else ("and", tuple(fs))
    if not isinstance(body, Pred):
        return None
    bound = _abs_bound(body)
    if bound is None:
        return None
    name, c = bound
    tail = iv is not None and (iv.lo.t_coef, iv.lo.value) == (1.0, -ULTIMATE_WINDOW)
    whole = iv is None or (iv.lo.t_coef == 0 and iv.lo.value == 0)
    reaches_end = iv is None or iv.hi.value == math.inf or (iv.hi.t_coef == 1 and iv.hi.value >= 0)
    if not reaches_end:
        return None
    m = _X1.match(name)
    if m and tail:
        return ("ub", int(m.group(1)), c)
    m = _U.match(name)
    if m and whole:
        return ("u", int(m.group(1)), c)
    return None


def _abs_bound(p: Pred):
    """``(signal, c)`` of ``abs(signal) < c`` (or ``<=``, or ``c > abs(signal)``)."""
    if p.op in ("<", "<="):
        a, c = p.left, p.right
    else:
        a, c = p.right, p.left
    if not isinstance(c, Num):
        return None
    if isinstance(a, Arith) and a.op == "abs" and isinstance(a.args[0], Sig):
        return a.args[0].name, c.value
    return None


def _eval_fragment(f, subs: Sequence[Mapping]) -> float:
    kind = f[0]
    if kind == "const":
        return f[1]
    if kind == "not":
        return -_eval_fragment(f[1], subs)
    if kind in ("and", "or"):
        vals = [_eval_fragment(g, subs) for g in f[1]]
        return min(vals) if kind == "and" else max(vals)
    _, i, c = f
    if i > len(subs):
        raise InputError(f"requirement: subsystem {i} does not exist (N = {len(subs)})")
    key = "ultimate_bound" if kind == "ub" else "max_abs_u"
    v = subs[i - 1][key]
    if v is None or not math.isfinite(float(v)):
        return -math.inf
    return c - float(v)


def as_requirement(value: str | Requirement) -> Requirement:
    """A :class:`Requirement` from a formula text (or itself)."""
    if isinstance(value, Requirement):
        return value
    if not isinstance(value, str):
        raise InputError(f"requirement: expected an STL formula (a string), got {value!r}")
    return parse_requirement(value)


def verdict_of(requirement: Requirement, rho: float) -> dict:
    """``{"formula", "robustness", "satisfied"}`` (JSON-ready: -inf for an unfinished run)."""
    return {"formula": requirement.text, "robustness": float(rho), "satisfied": satisfied(rho)}


def with_requirement(result, requirement: Requirement):
    """``result`` with ``info["requirement"]`` = :func:`verdict_of` its robustness."""
    from dataclasses import replace

    rho = requirement.of_result(result)
    return replace(result, info={**result.info, "requirement": verdict_of(requirement, rho)})


def formula_field(value, fld: str, fail) -> str | None:
    """A spec's STL formula field, parsed at reading time: ``fail(fld, msg)`` on a syntax
    error (the message names the column); None when absent."""
    if value is None:
        return None
    if not isinstance(value, str):
        fail(fld, f"expected an STL formula (a string), got {value!r}")
    try:
        parse_requirement(value)
    except InputError as exc:
        fail(fld, str(exc).removeprefix("requirement: "))
    return value.strip()
