"""Reproduce the paper: both examples x (proposed, domination, nonadaptive), Figs. 1-14."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

from .._atomic import write_text
from ..front import simulate
from ..report import summary_rows, summary_table
from ..sim import SimulationResult

EXAMPLES = ("example1", "example2")
CONTROLLERS = ("proposed", "domination", "nonadaptive")


def reproduce(
    out_dir: str | Path = "out",
    *,
    progress: Callable[[str], None] | None = print,
    plots: bool = True,
) -> dict[str, dict[str, SimulationResult]]:
    """Run every (example, controller) pair; write CSVs, ``comparison.{txt,md,json}``, figures.

    Returns ``{example: {controller: result}}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict[str, SimulationResult]] = {e: {} for e in EXAMPLES}
    total = len(EXAMPLES) * len(CONTROLLERS)
    k = 0
    for example in EXAMPLES:
        for controller in CONTROLLERS:
            k += 1
            if progress:
                progress(f"[{k}/{total}] {example} {controller} ...")
            start = time.perf_counter()
            r = simulate(example, backend="reference", controller=controller)
            runs[example][controller] = r
            r.to_csv(out / f"{example}_{controller}.csv")
            if progress:
                L = r.info.get("domination_L")
                extra = f", L = {L[0]:g}" if L else ""
                progress(
                    f"      {r.status} in {time.perf_counter() - start:.1f} s "
                    f"({r.stats['nfev']} RHS calls{extra})"
                )
    results = [r for e in EXAMPLES for r in runs[e].values()]
    table = summary_table(results)
    write_text(out / "comparison.txt", table + "\n")
    write_text(out / "comparison.md", summary_table(results, markdown=True) + "\n")
    write_text(out / "comparison.json", json.dumps(summary_rows(results), indent=2) + "\n")
    if plots:
        from .figures import paper_figures

        if progress:
            progress("figures ...")
        paths = paper_figures(runs["example1"], runs["example2"], out)
        if progress:
            progress(f"      wrote {paths[0].name} ... {paths[-1].name}")
    if progress:
        progress(table)
    return runs
