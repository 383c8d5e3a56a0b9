"""Plain-text tables of results (printed by the CLI, written next to the CSVs)."""

from __future__ import annotations

from collections.abc import Iterable

from .sim.result import SimulationResult


def _fmt(v, spec: str) -> str:
    if v is None:
        return "never" if spec == "settle" else "-"
    if spec == "settle":
        return f"{v:.2f}"
    return f"{v:{spec}}"


SUMMARY_COLUMNS = (
    ("scenario", "scenario", "s"),
    ("controller", "controller", "s"),
    ("subsystem", "i", "d"),
    ("ultimate_bound", "ult. bound |x_i1|", ".3e"),
    ("settling_time", "settling (s)", "settle"),
    ("iae_x1", "IAE x_i1", ".4f"),
    ("max_abs_u", "max |u_i|", ".2f"),
    ("final_Pihat", "final Pihat_i", ".4f"),
    ("L", "L", "s"),
)


def summary_rows(results: Iterable[SimulationResult]) -> list[dict]:
    """Flatten results to one row per (run, subsystem), with the domination L if any."""
    rows = []
    for r in results:
        Ls = r.info.get("domination_L")
        for row in r.summary():
            L = Ls[row["subsystem"] - 1] if Ls else None
            rows.append(
                {
                    "scenario": r.scenario,
                    "status": r.status,
                    **row,
                    "L": "-" if L is None else f"{L:g}",
                }
            )
    return rows


def summary_table(results: Iterable[SimulationResult], *, markdown: bool = False) -> str:
    """Aligned table (or Markdown) of :func:`summary_rows`."""
    results = list(results)
    rows = summary_rows(results)
    head = [h for _, h, _ in SUMMARY_COLUMNS]
    body = [[_fmt(row[k], spec) for k, _, spec in SUMMARY_COLUMNS] for row in rows]
    if markdown:
        head = [h.replace("|", "\\|") for h in head]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in body]
        return "\n".join(lines)
    widths = [
        max(len(h), *(len(r[c]) for r in body)) if body else len(h) for c, h in enumerate(head)
    ]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
    lines += [fmt.format(*r) for r in body]
    lines = [line.rstrip() for line in lines]
    notes = [f"{r.scenario}/{r.controllers[0]}: {r.message}" for r in results if not r.ok]
    return "\n".join(lines + notes)
