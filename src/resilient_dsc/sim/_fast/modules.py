"""The compiled engine as one module on disk, keyed by the hash of its source (compile once).

The module text is: a key line, the constants of the engine's contract (:mod:`.contract`,
emitted as assignments: ``C_STATUS = 6`` ...), then the sources of :data:`ENGINE_SOURCES` in
that order: the head (imports; the law functions of :mod:`resilient_dsc.control.laws` compiled
from their own code objects by :mod:`.jitlaws`, so the compiled driver runs the very same
functions as the reference path), the plant evaluator (a plant is data: :mod:`.codegen` turns
it into tables), the right-hand side, the recording, the carry, the step loop and the
integrators. Each source opens with a *prelude*, ``if TYPE_CHECKING:`` imports of the names it
uses of the contract and of the earlier sources (so ``ruff`` checks every name), which is
dropped from the joined text. None of it depends on a plant, so there is one module per version
of the engine: its file name is ``rdsc_<sha256[:20]>.py`` of that text, which holds the Numba
version and the hash of ``laws.py``, ``jitlaws.py`` and ``health.py``, so a change of the law,
an integrator or Numba gives a new module, while every plant of every later run imports the
same one and Numba's ``cache=True`` loads its machine code from ``__pycache__`` beside it.

Directory: :func:`.cache.cache_dir` (``$RESILIENT_DSC_CACHE/compiled`` or
``~/.cache/resilient-dsc/compiled``).
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import os
import sys
import tempfile
from functools import lru_cache
from pathlib import Path
from types import ModuleType

import numba

from ...control import laws
from . import contract, inline_copy
from .cache import cache_dir

_KEY = '''"""The compiled engine of resilient_dsc.sim._fast (made from its sources)."""
# key: numba {numba}, laws.py + jitlaws.py + health.py {laws}
'''


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


#: source files of the engine, in module order: each names in its prelude what it uses of the
#: sources before it (never of a later one; :func:`check_preludes`); a function is compiled
#: when first called
ENGINE_SOURCES = (
    "head_src.py",  # imports, the jit decorators, the twin maker
    "plant_eval_src.py",  # psi_all / phi_all from the plant's tables
    "rhs_src.py",  # the closed-loop RHS and the outputs u_i, y_i, phi_i; X(0)
    "record_src.py",  # the output record, its rows and the running metrics
    "carry_src.py",  # the carry of a run split into calls
    "loop_src.py",  # the one step loop ``_drive`` and the helpers every stepper shares
    "rk_src.py",  # the explicit Runge-Kutta pairs as a stepper
    "parallel_src.py",  # the parallel twins (large loops)
    "sampled_src.py",  # the sampled-data real loop
    "rosenbrock_src.py",  # the stiff Rosenbrock-W integrator (a stepper)
    "multistep_src.py",  # LSODA: Adams / BDF with automatic switching (a stepper)
)

#: what a prelude may import besides the earlier sources: the contract's constants (emitted
#: into the header) and the stepper protocol's names (bound by ``_twin``)
_DECLARED = (".contract", ".stepper")


def _prelude_span(tree: ast.Module) -> tuple[int, int] | None:
    """Lines ``(first, last)`` (1-based) of the prelude: ``from typing import TYPE_CHECKING``
    and the ``if TYPE_CHECKING:`` block of imports after it."""
    first = last = None
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module == "typing":
            first = node.lineno
        elif isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            last = node.end_lineno
            break
    return None if first is None or last is None else (first, last)


def _strip_prelude(text: str) -> str:
    """``text`` without its prelude (the names exist in the joined module)."""
    span = _prelude_span(ast.parse(text))
    if span is None:
        return text
    lines = text.split("\n")
    return "\n".join(lines[: span[0] - 1] + lines[span[1] :])


def prelude_imports(text: str) -> dict[str, list[str]]:
    """The prelude's imports of a source: module (``.rhs_src``) -> names."""
    tree = ast.parse(text)
    out: dict[str, list[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for imp in node.body:
                if isinstance(imp, ast.ImportFrom):
                    key = "." * imp.level + (imp.module or "")
                    out.setdefault(key, []).extend(a.name for a in imp.names)
    return out


def _top_level_names(text: str) -> set[str]:
    names: set[str] = set()
    for node in ast.parse(text).body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                for n in ast.walk(target):
                    if isinstance(n, ast.Name):
                        names.add(n.id)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def check_preludes() -> list[str]:
    """Problems of the declared order (empty: none): a prelude importing from a later
    source, from an undeclared module, or a name its source does not define."""
    from . import contract, stepper

    here = Path(__file__).parent
    declared = {
        ".contract": set(contract.engine_constants()),
        ".stepper": {n for n in vars(stepper) if n.startswith("_stepper_")},
    }
    problems = []
    for k, name in enumerate(ENGINE_SOURCES):
        text = (here / name).read_text()
        for module, names in prelude_imports(text).items():
            source = module.lstrip(".") + ".py"
            if module in _DECLARED:
                defined = declared[module]
            elif source in ENGINE_SOURCES[:k]:
                defined = _top_level_names((here / source).read_text())
            else:
                problems.append(f"{name}: imports from {module}, not an earlier engine source")
                continue
            problems += [f"{name}: {module} defines no {n}" for n in names if n not in defined]
    return problems


_REAL_CALL = ("_jit", "_jit_parallel", "_jit_leaf")


def _real_calls(texts: dict[str, str]) -> set[str]:
    """Names of the functions the sources compile as real calls (``@_jit``, ``_twin(.., _jit)``)."""
    names: set[str] = set()
    for text in texts.values():
        for node in ast.parse(text).body:
            if isinstance(node, ast.FunctionDef):
                if any(getattr(d, "id", None) in _REAL_CALL for d in node.decorator_list):
                    names.add(node.name)
            elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
                call = node.value
                if getattr(call.func, "id", None) == "_twin" and len(call.args) > 2:
                    if getattr(call.args[2], "id", None) in _REAL_CALL:
                        names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def check_literal_calls(texts: dict[str, str] | None = None) -> list[str]:
    """Calls of a real call (a function compiled on its own) with a literal integer or boolean
    argument (empty: none). Numba types such an argument ``Literal[int](0)`` and compiles the
    callee once more for it, beside its ``int64`` signature: write ``np.int64(0)``.
    ``texts``: source name -> text (default: :data:`ENGINE_SOURCES` as on disk)."""
    here = Path(__file__).parent
    if texts is None:
        texts = {name: (here / name).read_text() for name in ENGINE_SOURCES}
    real = _real_calls(texts)
    problems = []
    for name, text in texts.items():
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) in real:
                for k, arg in enumerate(node.args):
                    value = arg.operand if isinstance(arg, ast.UnaryOp) else arg
                    if isinstance(value, ast.Constant) and isinstance(value.value, int):
                        problems.append(
                            f"{name}:{node.lineno}: {node.func.id}() gets the literal "
                            f"{ast.unparse(arg)} as argument {k + 1}"
                        )
    return problems


@lru_cache(maxsize=1)
def module_source() -> str:
    """Text of the engine module: the key, the contract's constants, then the sources of
    :data:`ENGINE_SOURCES` in order, each without its prelude."""
    here = Path(__file__).parent
    deps = "".join(
        p.read_text() for p in (Path(laws.__file__), here / "jitlaws.py", here / "health.py")
    )
    laws_hash = _digest(deps)[:16]
    body = "\n\n".join(_strip_prelude((here / name).read_text()) for name in ENGINE_SOURCES)
    key = _KEY.format(numba=numba.__version__, laws=laws_hash)
    return key + contract.engine_header() + "\n" + body


def engine_module() -> ModuleType:
    """The compiled engine (written to the cache and imported once per process)."""
    return load_module(module_source())


def load_module(source: str) -> ModuleType:
    """Write ``source`` into the cache (once, atomically) and import it."""
    name = "rdsc_" + _digest(source)[:20]
    mod = sys.modules.get(name)
    if mod is not None:
        return mod
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    inline_copy.install()  # the engine's inlining copies each scope once (compile time)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod
