"""Error types shared by every module that reads user input."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input (scenario file, sweep spec, command-line value).

    The CLI prints ``error: <str(err)>`` on one line and exits with code 2; by convention
    ``str(err)`` reads ``FILE: FIELD: what is wrong``.
    """


class SimulationError(RuntimeError):
    """A run that did not finish (diverged, non-finite, integrator failure); CLI exit 3."""
