"""``resilient-dsc list``: the shipped scenarios, one line each."""

from __future__ import annotations

import argparse

from ..scenarios import list_scenarios

NAME = "list"
HELP = "list the shipped scenarios"
ORDER = 5


def add_arguments(p: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> int:
    rows = list_scenarios()
    width = max(len(name) for name, _ in rows)
    for name, description in rows:
        print(f"{name:<{width}}  {description}")
    return 0
