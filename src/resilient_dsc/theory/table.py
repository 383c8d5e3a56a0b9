"""Readable terminal table of a :class:`~resilient_dsc.theory.report.DesignReport`.

The words ``OK`` / ``FAIL`` / ``n/e`` (not evaluable) are always printed; ANSI colours are added
only when asked (the CLI asks when stdout is a terminal).
"""

from __future__ import annotations

import math

from .a2 import DEN_FLOOR
from .report import DesignReport, SubsystemReport

_COLOURS = {"OK": "\033[32m", "FAIL": "\033[31m", "n/e": "\033[33m"}
_RESET = "\033[0m"


def _num(v: float | None, width: int = 12) -> str:
    if v is None:
        return " " * (width - 1) + "-"
    if not math.isfinite(v):
        return f"{v!s:>{width}}"
    return f"{v:>{width}.6g}"


def _word(holds: bool | None, colour: bool) -> str:
    w = "n/e" if holds is None else ("OK" if holds else "FAIL")
    text = f"{w:<4}"
    return f"{_COLOURS[w]}{text}{_RESET}" if colour else text


def _poles(s: SubsystemReport) -> str:
    parts = []
    for z in s.observer_poles or ():
        if abs(z.imag) < 1e-4 * max(1.0, abs(z)):  # defective roots: ~eps^(1/n) noise
            parts.append(f"{z.real:.4g}")
        else:
            parts.append(f"{z.real:.4g}{z.imag:+.4g}j")
    return ", ".join(parts)


def format_report(report: DesignReport, *, colour: bool = False) -> str:
    """The report as aligned text: one block per subsystem, OK/FAIL per line."""
    lines = [
        f"check {report.scenario} (N = {report.N}) from {report.source}",
        f"A2 box ({report.box_origin}):",
    ]
    box = report.box
    items = [f"{k} in [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in box.items()]
    for c in range(0, len(items), 4):
        lines.append("    " + "; ".join(items[c : c + 4]))
    lines.append(
        f"    {report.samples} Sobol samples per psi (seed {report.seed}) + local maximisation; "
        f"denominator floor {DEN_FLOOR:g}"
    )
    w = 36
    for s in report.subsystems:
        i, n = s.index, s.order
        lines += ["", f"subsystem {i}: n = {n}, {s.controller} controller"]
        if s.P_s_norm is not None:
            lines.append(
                f"  observer: A_s {'Hurwitz' if s.hurwitz else 'NOT Hurwitz'}, poles of A_s "
                f"{_poles(s)} (observer error poles = D x these)"
            )
            lines.append(
                f"  ||P_s|| (6) = {s.P_s_norm:.6g}   ||B_s|| = {s.B_s_norm:.6g}   "
                f"Lyapunov residual = {s.lyapunov_residual:.1e}"
            )
            lines.append(
                f"  omega_{i},1 (12) = {s.omega1:.6g}   omega_{i},2 (14) = {s.omega2:.6g}   "
                f"D_min_theorem = 4 omega_{i},1 = {s.D_min_theorem:.6g} (D = {s.D:g})"
            )
            lines.append(f"  Case II set: |z_{i},{n}| <= 0.8814 delta_{i} = {s.case2_z_bound:.6g}")
            lines.append(
                f"  {'':4}  {'Theorem 1 / Remark 5 (docs/method.md §4)':<{w}}"
                f"{'value':>12}{'required':>12}{'margin':>12}"
            )
            for c in s.conditions:
                if c.holds is None:
                    lines.append(
                        f"  {_word(None, colour)}  {c.name:<{w}}  not evaluable: needs "
                        "M_Phi and iota of the proof"
                    )
                else:
                    lines.append(
                        f"  {_word(c.holds, colour)}  {c.name:<{w}}"
                        f"{_num(c.value)}{_num(c.required)}{_num(c.margin)}"
                    )
        else:
            lines.append("  Theorem 1 concerns the proposed controller: no gain conditions")
        lines.append(
            f"  {'':4}  {'A2 (k_estimated: sampled lower bound)':<{w}}"
            f"{'k_given':>12}{'k_estimated':>12}"
        )
        for e in s.a2:
            lines.append(
                f"  {_word(e.holds, colour)}  {f'psi_{i},{e.m}':<{w}}"
                f"{_num(e.k_given)}{_num(e.k_estimated)}"
            )
            if e.counterexample is not None:
                ce = e.counterexample
                pt = ", ".join(f"{k} = {v:.6g}" for k, v in ce["point"].items())
                lines.append(
                    f"        counterexample: |psi_{i},{e.m}| = {ce['abs_psi']:.6g} > k * den = "
                    f"{e.k_given:g} * {ce['denominator']:.6g} = {ce['bound']:.6g} at {pt}"
                )
        a = s.a3
        lines.append(
            f"  {_word(a.holds, colour)}  A3: phi_{i} in [{a.phi_min:.6g}, {a.phi_max:.6g}] "
            f"(min at t = {a.t_phi_min:.4g} s, max at t = {a.t_phi_max:.4g} s), "
            f"max |dphi_{i}/dt| = {a.dphi_max:.6g} at t = {a.t_dphi_max:.4g} s"
        )
        if a.fault is not None:
            f = a.fault
            lines.append(
                f"        with its {f['type']}: phi_{i} in [{f['phi_lo']:.6g}, {f['phi_hi']:.6g}], "
                f"max |dphi_{i}/dt| <= {f['dphi_hi']:.6g}"
                + ("" if f["a3_holds"] else "  (A3 violated: phi reaches 0 or jumps)")
            )
    lines.append("")
    lines.append(
        "all evaluable conditions, A2 and A3 hold"
        if report.all_hold
        else "NOT all evaluable conditions hold: Theorem 1 does not cover these gains "
        "(sufficient conditions; a simulation may still converge)"
    )
    lines += [f"note: {n}" for n in report.notes]
    return "\n".join(lines)
