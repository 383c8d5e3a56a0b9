"""Command-line interface: ``resilient-dsc COMMAND ...`` (also ``python -m resilient_dsc``).

Each command is one module in :mod:`resilient_dsc.commands` defining

    NAME: str                      # the sub-command, e.g. "run"
    HELP: str                      # one line for ``--help``
    def add_arguments(parser): ... # argparse arguments
    def main(args) -> int: ...     # exit code

so commands are found by listing that package (a registry, not an if-chain). Bad input
(:class:`~resilient_dsc.errors.InputError`) prints ``error: FILE: FIELD: what is wrong`` and
exits 2; a run that fails prints its message and exits 3; ``falsify`` exits 4 when it finds
a violation; ``tune`` exits 5 when the chosen gains fail validation, ``design`` when the
design does not hold on the held-out profiles; ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import commands as _commands_pkg
from .errors import InputError, SimulationError


def _command_modules():
    mods = []
    for info in sorted(pkgutil.iter_modules(_commands_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        mods.append(importlib.import_module(f"{_commands_pkg.__name__}.{info.name}"))
    return sorted(mods, key=lambda m: getattr(m, "ORDER", 100))


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's usage errors: one line, exit 2
        print(f"error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="resilient-dsc",
        description="Decentralized adaptive DSC with corrupted outputs (Jeong & Yoo 2020).",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_main=mod.main)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._main(args) or 0)
    except InputError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
