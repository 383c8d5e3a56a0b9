"""The closed loop as a Model Exchange FMU: plant (1) + every continuous-time controller.

Continuous states are the project's closed-loop state vector ``X = [x; c_1; ...; c_N]``
(:class:`~resilient_dsc.sim.closed_loop.ClosedLoop`: plant states ``x{i}_{j}`` first, then
each controller's states ``xhat{i}_{j}``, ``nubar{i}_{j}``, ``Pihat{i}``). The C right-hand
side does what ``ClosedLoop.rhs`` does, in the same order: ``phi_i(t)``, ``y_i = phi_i x_{i,1}``,
``u_i`` and the controller derivatives from the law (the C of
:func:`resilient_dsc.export_c.generator.law_code`), then ``psi_{i,j}`` (C from the expression
trees, :func:`~.c_expr.emit_c`) plus the chain term ``x_{i,j+1}`` or ``u_i``. At the end of
initialization the plant starts from the parameters ``x{i}_{j}_0`` and each controller from
its first measurement ``y_i(0)`` (docs/method.md §3).
"""

from __future__ import annotations

from collections import ChainMap
from dataclasses import dataclass

from ..control import make_controller
from ..control.gains import Gains, ProposedGains
from ..export_c.generator import TANH2_OVER_Z, law_code
from ._csource import comment_safe, defaults_function, fill_gains, kinds_array, model_header
from .c_expr import emit_c, helpers_for
from .variables import (
    Variable,
    derivative_variables,
    gain_parameters,
    parameter,
    state_descriptions,
)


@dataclass(frozen=True)
class ModelSource:
    """A generated FMU model: its variables and the two C files."""

    variables: tuple[Variable, ...]
    n_states: int
    header: str  #: model.h
    source: str  #: model.c


def closed_loop_model(scenario, gains: list[Gains], guid: str) -> ModelSource:
    """Variables and C of the closed loop of ``scenario`` with the resolved ``gains``."""
    plant = scenario.plant
    N = plant.N
    off = plant.offsets
    ctrls = [make_controller(g) for g in gains]
    cnames = [c.state_names(i) for i, c in enumerate(ctrls, 1)]
    pnames = plant.state_names()
    u_deps = [(f"x{i}_1", *cnames[i - 1]) for i in range(1, N + 1)]

    states: list[Variable] = []
    for i, sub in enumerate(plant.subsystems, 1):
        for j in range(1, sub.n + 1):
            states.append(
                Variable(
                    f"x{i}_{j}",
                    "output",
                    "continuous",
                    "calculated",
                    f"plant state x_{i},{j} of (1)",
                )
            )
    for i, c in enumerate(ctrls, 1):
        for name, text in zip(cnames[i - 1], state_descriptions(c.kind, i, c.n), strict=True):
            states.append(Variable(name, "local", "continuous", "calculated", text))
    derivs = derivative_variables(plant, u_deps)
    for i in range(1, N + 1):
        for name in cnames[i - 1]:
            derivs.append(
                Variable(
                    f"der({name})",
                    "local",
                    "continuous",
                    "calculated",
                    f"d {name} / dt (the law of controller {i})",
                    derivative_of=name,
                    depends=u_deps[i - 1],
                )
            )
    outputs = []
    for i in range(1, N + 1):
        outputs.append(
            Variable(
                f"u{i}",
                "output",
                "continuous",
                "calculated",
                f"input u_{i} of the plant (35) / docs/method.md §6, from y_{i} only",
                depends=u_deps[i - 1],
            )
        )
    for i in range(1, N + 1):
        outputs.append(
            Variable(
                f"y{i}",
                "output",
                "continuous",
                "calculated",
                f"measured output y_{i} = phi_{i}(t) x_{i},1 of (1)",
                depends=(f"x{i}_1",),
            )
        )
    for i in range(1, N + 1):
        outputs.append(
            Variable(
                f"phi{i}", "output", "continuous", "calculated", f"sensitivity phi_{i}(t) of (1)"
            )
        )
    x0 = [
        parameter(f"{name}_0", v, f"initial plant state x_{name[1:].replace('_', ',')}(0)")
        for name, v in zip(pnames, plant.x0, strict=True)
    ]
    gps = [gain_parameters(g, i) for i, g in enumerate(gains, 1)]
    variables = states + derivs + outputs + x0 + [v for gp in gps for v in gp.variables]
    vr = {v.name: k for k, v in enumerate(variables)}
    nx = len(states)
    assert len(derivs) == nx and all(
        d.derivative_of == s.name for d, s in zip(derivs, states, strict=True)
    )

    laws = [law_code(g, i, f"law{i}_", sample=False) for i, g in enumerate(gains, 1)]
    coff = [off[-1]]
    for c in ctrls:
        coff.append(coff[-1] + c.n_states)
    header = model_header(
        what="closed loop (plant (1) + continuous-time local controllers), model exchange",
        scenario=scenario.name,
        guid=guid,
        cs=False,
        variables=variables,
        n_states=nx,
        typedefs=[law.typedef for law in laws],
        members=[f"law{i}_gains g{i};" for i in range(1, N + 1)],
    )
    helper = TANH2_OVER_Z if any(isinstance(g, ProposedGains) for g in gains) else ""
    src = [
        f"/* model.c -- closed loop of scenario '{comment_safe(scenario.name)}' (model exchange).",
        " * Generated by resilient-dsc export-fmu. Do not edit. Mirrors",
        " * resilient_dsc/sim/closed_loop.py (ClosedLoop.rhs), model/plant.py and",
        " * control/laws.py operation by operation. */",
        "#include <math.h>",
        "",
        '#include "model.h"',
        "",
        "@HELPERS@",
        helper,
        *(law.functions for law in laws),
        kinds_array(variables),
        "",
        defaults_function(variables),
        "double model_sample_period(const model_data *m)\n{\n    (void)m;\n    return 0.0;\n}\n",
        "int model_do_step(model_data *m, double h)\n{\n    (void)m;\n    (void)h;\n"
        "    return 1;\n}\n",
    ]
    phi_c = [emit_c(s.sensitivity, {"t": "t"}) for s in plant.subsystems]
    init = ["void model_initialize(model_data *m)", "{", "    double *r = m->r;"]
    init.append("    const double t = m->time;")
    for i in range(1, N + 1):
        init += fill_gains(gps[i - 1], vr, f"(&m->g{i})")
    for k, name in enumerate(pnames):
        init.append(f"    r[{k}] = r[{vr[name + '_0']}]; /* {name}(0) */")
    init.append("    (void)t;")
    for i in range(1, N + 1):  # ClosedLoop.initial_state: controller i from y_i(0)
        init.append(
            f"    law{i}_init(&m->g{i}, ({phi_c[i - 1]}) * r[{off[i - 1]}], r + {coff[i - 1]});"
        )
    init += ["}", ""]
    ev = [
        "void model_evaluate(model_data *m)",
        "{",
        "    double *r = m->r;",
        "    const double t = m->time;",
        "    const double *x = r;",
        "    double *dx = r + NX;",
        f"    double u[{N}];",
        "    (void)t;",
    ]
    for i in range(1, N + 1):  # ClosedLoop.rhs: phi, y, u and the controller's derivatives
        ev.append(f"    r[{vr[f'phi{i}']}] = {phi_c[i - 1]};")
        ev.append(f"    r[{vr[f'y{i}']}] = r[{vr[f'phi{i}']}] * x[{off[i - 1]}];")
        ev.append(
            f"    u[{i - 1}] = law{i}_rhs(&m->g{i}, r[{vr[f'y{i}']}], x + {coff[i - 1]}, "
            f"dx + {coff[i - 1]});"
        )
        ev.append(f"    r[{vr[f'u{i}']}] = u[{i - 1}];")
    first = {f"x{l}_1": f"x[{off[l - 1]}]" for l in range(1, N + 1)}
    for i, sub in enumerate(plant.subsystems, 1):  # Plant.rhs_into: psi, then the chain term
        own = {"t": "t", f"u{i}": f"u[{i - 1}]"}
        own.update({f"x{i}_{j}": f"x[{off[i - 1] + j - 1}]" for j in range(1, sub.n + 1)})
        slots = ChainMap(own, first)
        for j, e in enumerate(sub.psi):
            k = off[i - 1] + j
            chain = f"x[{k + 1}]" if j < sub.n - 1 else f"u[{i - 1}]"
            ev.append(f"    dx[{k}] = {emit_c(e, slots)};")
            ev.append(f"    dx[{k}] += {chain};")
    ev += ["}", ""]
    tail = "\n".join(init) + "\n" + "\n".join(ev)
    source = "\n".join(src).replace("@HELPERS@", helpers_for(tail)) + "\n" + tail
    return ModelSource(tuple(variables), nx, header, source)
