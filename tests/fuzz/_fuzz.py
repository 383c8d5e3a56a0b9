"""Shared pieces of the input fuzz: profiles, the per-example CPU guard, mutation strategies.

Every target is fuzzed twice: a short default profile (``FAST``, derandomized so ``make test``
is reproducible) and a long one behind ``@pytest.mark.slow`` (``SLOW``, random seed each run).
Each example runs under :func:`bounded`: a CPU-time timer (``ITIMER_VIRTUAL``, so a loaded
machine does not trip it) raising :class:`Hang`. :data:`COUNTS` records how each example
ended (printed at the end of the run by ``conftest.py``).
"""

from __future__ import annotations

import copy
import math
import re
import signal
import tomllib
from collections import Counter
from contextlib import contextmanager
from datetime import UTC, date, datetime, time
from importlib import resources
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import event as _event
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from resilient_dsc.errors import InputError

FAST_EXAMPLES = 200  #: examples per target in the default run
SLOW_EXAMPLES = 5000  #: examples per target with ``-m slow``
GUARD_S = 5.0  #: CPU seconds one example may take (the slowest legitimate one takes ~10 ms)

_COMMON = dict(
    deadline=None,  # wall-clock deadlines are flaky on a shared machine: :func:`bounded` instead
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)
FAST = settings(max_examples=FAST_EXAMPLES, derandomize=True, **_COMMON)
SLOW = settings(max_examples=SLOW_EXAMPLES, **_COMMON)

#: (target, outcome) -> number of examples
COUNTS: Counter[tuple[str, str]] = Counter()

REPO = Path(__file__).resolve().parents[2]


def event(text: str) -> None:
    """``hypothesis.event`` (statistics), also callable from a plain parametrized test."""
    try:
        _event(text)
    except InvalidArgument:
        pass


class Hang(Exception):
    """An example used more than :data:`GUARD_S` CPU seconds (an ``Exception``, so that
    Hypothesis shrinks and prints the example; the code under test never catches it: the
    loaders catch only named exception types)."""


@contextmanager
def bounded(seconds: float = GUARD_S):
    """Raise :class:`Hang` if the block uses more than ``seconds`` of CPU time."""

    def _alarm(signum, frame):
        raise Hang(f"input took more than {seconds} CPU seconds")

    old = signal.signal(signal.SIGVTALRM, _alarm)
    signal.setitimer(signal.ITIMER_VIRTUAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_VIRTUAL, 0)
        signal.signal(signal.SIGVTALRM, old)


#: ``SOURCE: FIELD: message`` on one line (FIELD has no ": ", the message is not empty)
def error_shape(source: str) -> re.Pattern:
    return re.compile(rf"^{re.escape(source)}: (?:(?!: )[^\n])+?: [^\n]+$")


def check_outcome(target: str, fn, source: str, valid_type: type):
    """Run ``fn()`` under the guard: it returns a ``valid_type`` or raises a well-formed
    :class:`InputError`; anything else fails the test. Returns the object (or None)."""
    try:
        with bounded():
            obj = fn()
    except InputError as exc:
        text = str(exc)
        assert error_shape(source).match(text), f"badly shaped InputError: {text!r}"
        field = text[len(source) + 2 :].split(": ", 1)[0]
        COUNTS[(target, "InputError")] += 1
        root = re.sub(r"\[\d+\]", "[i]", field.split(".")[0])[:40]
        event(f"InputError at {root}")
        return None
    assert isinstance(obj, valid_type), f"returned {type(obj).__name__}, not {valid_type}"
    COUNTS[(target, "valid")] += 1
    event("valid")
    return obj


# ----------------------------------------------------------------------------- base trees
def shipped_table(name: str) -> dict:
    text = resources.files("resilient_dsc.scenarios").joinpath(f"data/{name}.toml").read_text()
    return tomllib.loads(text)


def _realloop_table() -> dict:
    """Example 2 with every real-loop table (sample period, sensors, actuator, fault)."""
    data = shipped_table("example2")
    data["sample_period"] = 0.005
    data["sensor"] = {"quantum": 1e-3, "noise": {"std": 0.01, "seed": 1, "kind": "white"}}
    data["actuator"] = {"u_max": 50.0}
    data["subsystems"][0]["fault"] = {"type": "step", "time": 5.0, "value": 0.4}
    data["subsystems"][1]["sensor"] = {"noise": {"std": 0.02, "kind": "colored", "tau": 0.05}}
    data["subsystems"][2]["fault"] = {"type": "dropout", "time": 1, "period": 2, "duration": 0.5}
    return data


def _domination_table() -> dict:
    return {
        "name": "chain",
        "horizon": 1.0,
        "output_step": 0.01,
        "constants": {"w": 2.0, "w2": "w**2"},
        "subsystems": [
            {
                "x0": [0.5, -0.2],
                "sensitivity": "1 + 0.1*sin(w*t)",
                "psi": ["0", "0.1*sin(x1_1)"],
                "controller": {"type": "domination", "L": 2.0},
            },
            {
                "x0": [0.1, 0.0, 0.0],
                "sensitivity": 1,
                "psi": ["0", "x1_1", "w2*x2_1"],
                "controller": {"type": "domination", "a": [3, 3, 1], "c": [1.0, 2.0, 3.0]},
            },
        ],
        "solver": {"method": "RK45", "rtol": 1e-6, "atol": 1e-8},
    }


def scenario_bases() -> list[dict]:
    smooth = tomllib.loads((REPO / "tests/data/smooth_n45.toml").read_text())
    return [
        shipped_table("example1"),
        shipped_table("example2"),
        smooth,
        _realloop_table(),
        _domination_table(),
    ]


def spec_bases() -> list[dict]:
    bases = [tomllib.loads(p.read_text()) for p in sorted((REPO / "sweeps").glob("*.toml"))]
    bases.append(
        {
            "scenario": "example2",
            "controllers": ["proposed", "domination"],
            "horizon": 2.0,
            "output_step": 0.05,
            "stable_bound": 1.0,
            "backend": "reference",
            "method": "RK45",
            "rtol": 1e-7,
            "atol": 1e-9,
            "max_step": 0.1,
            "max_nfev": 100000,
            "batch_size": 4,
            "grid": {
                "phi_amplitude": {"start": 0.0, "stop": 0.6, "num": 3},
                "phi_frequency": {"start": 0.5, "stop": 20.0, "num": 4, "scale": "log"},
                "gain.rho": 30.0,
                "gain.alpha[2]": {"values": [1.0, 2.0]},
            },
            "random": {
                "samples": 2,
                "seed": 7,
                "x0_scale": {"uniform": [0.5, 1.5]},
                "phi_phase": {"uniform": [0.0, 6.283185307179586]},
                "gain.L": {"loguniform": [1.0, 5.0]},
            },
        }
    )
    return bases


# ----------------------------------------------------------------------------- junk values
HOSTILE_TEXT = [
    "",
    " ",
    "nan",
    "inf",
    "-inf",
    "1e999",
    "1e-999",
    "9**9**9",
    "9^9^9",
    "10**400",
    "(" * 300 + "1" + ")" * 300,
    "-" * 5000 + "1",
    "+".join(["t"] * 3000),
    "__import__('os').system('echo pwned')",
    "x1_1.real",
    "().__class__",
    "lambda: 1",
    "[t for t in (1, 2)]",
    "{1: 2}",
    "'a'",
    "t if t else 1",
    "(x := 1)",
    "sin",
    "sin(t, t)",
    "atan2(t)",
    "min(*t)",
    "max(t, key=1)",
    "1/0",
    "log(0)",
    "sqrt(-1)",
    "x9_9",
    "u99",
    "\x00",
    "1\n+1",
    "1 # comment",
    "t\\\n+1",
    "é + ∞",
    "𝑡",
    "x" * 20_000,
]

_HUGE = [10**400, -(10**400), 2**63, 2**64, -(2**63) - 1, 10**20, 0, -1, 1]


def scalars() -> st.SearchStrategy:
    """A TOML-ish scalar of any type, including the awkward ones."""
    return st.one_of(
        st.booleans(),
        st.integers(min_value=-(2**70), max_value=2**70),
        st.sampled_from(_HUGE),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0]),
        st.text(max_size=30),
        st.sampled_from(HOSTILE_TEXT),
        st.datetimes(timezones=st.sampled_from([None, UTC])),
        st.just(date(2020, 1, 1)),
        st.just(time(12, 0)),
        st.just(datetime(1979, 5, 27, 7, 32)),
        st.none(),
    )


def junk() -> st.SearchStrategy:
    """Any value: scalars, lists, tables, deep nesting."""
    return st.one_of(
        scalars(),
        st.recursive(
            scalars(),
            lambda inner: st.one_of(
                st.lists(inner, max_size=4),
                st.dictionaries(st.text(max_size=8), inner, max_size=4),
            ),
            max_leaves=8,
        ),
        st.integers(min_value=50, max_value=250).map(_deep_list),
        st.integers(min_value=50, max_value=250).map(_deep_table),
    )


def _deep_list(depth: int):
    v: object = 1.0
    for _ in range(depth):
        v = [v]
    return v


def _deep_table(depth: int):
    v: object = {"x": 1.0}
    for _ in range(depth):
        v = {"a": v}
    return v


KEYS = st.one_of(
    st.sampled_from(["extra", "typo", "x0 ", "X0", "psi[1]", "a.b", "a: b", "line\nbreak", ""]),
    st.text(max_size=12),
)


# ----------------------------------------------------------------------------- mutations
def _paths(tree, prefix=()):
    """Every path (tuple of keys/indices) to a node of ``tree``, the root included."""
    out = [prefix]
    if len(prefix) > 12:  # inside a deep nest made by an earlier mutation: stop here
        return out
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(tree, list):
        for j, v in enumerate(tree):
            out += _paths(v, (*prefix, j))
    return out


def _get(tree, path):
    for p in path:
        tree = tree[p]
    return tree


@st.composite
def mutated(draw, bases: list[dict], max_mutations: int = 3):
    """A valid tree from ``bases`` with 0..max_mutations random edits (type, missing key,
    extra key, empty list, deep nesting, long string, awkward numbers)."""
    tree = copy.deepcopy(draw(st.sampled_from(bases)))
    for _ in range(draw(st.integers(min_value=0, max_value=max_mutations))):
        path = draw(st.sampled_from(_paths(tree)))
        node = _get(tree, path)
        parent = _get(tree, path[:-1]) if path else None
        op = draw(
            st.sampled_from(
                ["replace", "delete", "add_key", "empty", "nest", "long", "number", "swap"]
            )
        )
        if op == "replace" and path:
            parent[path[-1]] = draw(junk())
        elif op == "delete" and path:
            del parent[path[-1]]
        elif op == "add_key" and isinstance(node, dict):
            node[draw(KEYS)] = draw(junk())
        elif op == "empty" and path:
            parent[path[-1]] = draw(st.sampled_from([[], {}, ""]))
        elif op == "nest" and path:
            depth = draw(st.integers(min_value=1, max_value=250))
            parent[path[-1]] = _deep_list(depth) if draw(st.booleans()) else _deep_table(depth)
        elif op == "long" and path:
            n = draw(st.sampled_from([1000, 10_001, 100_000]))
            parent[path[-1]] = draw(st.sampled_from(["x", "1+", "(", "t*", "é"])) * n + "1"
        elif op == "number" and path:
            parent[path[-1]] = draw(
                st.one_of(st.sampled_from(_HUGE), st.floats(allow_nan=True, allow_infinity=True))
            )
        elif op == "swap" and path and isinstance(node, list) and node:
            parent[path[-1]] = node[::-1] if draw(st.booleans()) else node + node
        elif op == "add_key" and isinstance(node, list):
            node.append(draw(junk()))
    return tree


@st.composite
def mutated_bytes(draw, texts: list[bytes]):
    """Random bytes, or a valid file's bytes with random byte edits."""
    if draw(st.booleans()):
        return draw(st.binary(max_size=2000))
    data = bytearray(draw(st.sampled_from(texts)))
    for _ in range(draw(st.integers(min_value=1, max_value=8))):
        pos = draw(st.integers(min_value=0, max_value=max(len(data) - 1, 0)))
        op = draw(st.sampled_from(["flip", "insert", "delete", "cut", "deep"]))
        if op == "flip" and data:
            data[pos] = draw(st.integers(min_value=0, max_value=255))
        elif op == "insert":
            data[pos:pos] = draw(
                st.one_of(
                    st.binary(min_size=1, max_size=8),
                    st.sampled_from([b"=", b"[", b"]]", b'"', b"\n", b"\x00", b"\xff", b"nan"]),
                )
            )
        elif op == "delete" and data:
            del data[pos : pos + draw(st.integers(min_value=1, max_value=20))]
        elif op == "cut":
            del data[pos:]
        elif op == "deep":  # nested arrays / inline tables (tomllib recurses into them)
            n = draw(st.sampled_from([10, 300, 5000]))
            data[pos:pos] = draw(st.sampled_from([b"[", b"{a="])) * n
    return bytes(data)


def shipped_bytes() -> list[bytes]:
    files = [
        resources.files("resilient_dsc.scenarios").joinpath(f"data/{n}.toml")
        for n in ("example1", "example2")
    ]
    return [f.read_bytes() for f in files] + [(REPO / "tests/data/smooth_n45.toml").read_bytes()]


def spec_bytes() -> list[bytes]:
    return [p.read_bytes() for p in sorted((REPO / "sweeps").glob("*.toml"))]
