"""Shipped scenarios, looked up by name (a registry, not an if-chain)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .._gcpause import gc_paused
from .schema import Scenario, ScenarioError, load_toml

#: shipped name -> file inside ``resilient_dsc/scenarios/data``
SHIPPED: dict[str, str] = {
    "example1": "example1.toml",
    "example2": "example2.toml",
}


MAX_RING = 1_000_000  #: largest N of ``ring:N`` on the command line


def shipped_path(name: str) -> Path:
    """Path of a shipped scenario file."""
    return Path(str(resources.files("resilient_dsc.scenarios") / "data" / SHIPPED[name]))


def list_scenarios() -> list[tuple[str, str]]:
    """``(name, one-line description)`` of every shipped scenario."""
    return [(name, load_toml(shipped_path(name)).description) for name in SHIPPED]


@gc_paused()  # a scenario of many subsystems is many small acyclic objects
def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (``"example1"``) or a ``.toml`` file by path."""
    key = str(name_or_path)
    if key.startswith("ring:"):
        return _ring(key)
    if key in SHIPPED:
        return load_toml(shipped_path(key))
    path = Path(key)
    if path.suffix == ".toml" or _exists(path):
        return load_toml(path)
    raise ScenarioError(
        key,
        "scenario",
        f"not a shipped scenario ({', '.join(SHIPPED)}) nor a .toml file",
    )


def _exists(path: Path) -> bool:
    """``path.exists()`` that is False for names the OS refuses (too long, a NUL byte)."""
    try:
        return path.exists()
    except (OSError, ValueError):
        return False


def _ring(key: str) -> Scenario:
    """``ring:N`` -> :func:`resilient_dsc.scenarios.ring.pendulum_ring` (N pendulums)."""
    text = key.split(":", 1)[1]
    try:
        N = int(text)
    except ValueError:
        raise ScenarioError(
            key, "scenario", f"ring:N needs an integer N >= 2, got {text!r}"
        ) from None
    if N < 2:
        raise ScenarioError(key, "scenario", f"ring:N needs N >= 2, got {N}")
    if N > MAX_RING:  # a typo, not a study: building it would exhaust memory
        raise ScenarioError(key, "scenario", f"ring:N supports N <= {MAX_RING}, got {N}")
    from .ring import pendulum_ring

    return pendulum_ring(N)
