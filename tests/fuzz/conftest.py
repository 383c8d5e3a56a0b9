"""Prints how many fuzz examples ran per target and how they ended (see ``_fuzz.COUNTS``)."""

from __future__ import annotations


def pytest_terminal_summary(terminalreporter):
    from fuzz._fuzz import COUNTS

    if not COUNTS:
        return
    terminalreporter.section("fuzz cases")
    for target in sorted({t for t, _ in COUNTS}):
        outcomes = {o: n for (t, o), n in COUNTS.items() if t == target}
        total = sum(outcomes.values())
        detail = ", ".join(f"{o} {n}" for o, n in sorted(outcomes.items()))
        terminalreporter.write_line(f"{target}: {total} ({detail})")
