"""The plant's psi_{i,j} and phi_i(t) of (1), evaluated from their programs (source text).

This file is *never imported*: :mod:`.modules` puts its text into the one engine module
(:data:`.modules.ENGINE_SOURCES`), before the right-hand side, which calls ``psi_all`` and
``phi_all``. Nothing here
depends on a plant: a plant is its tables (:class:`~.codegen.PlantTables`), so a new plant, a
new expression shape or a changed number compiles nothing.

A program is a flat run of ``(opcode, argument)`` pairs (:data:`.contract.OPCODES`, read
here as ``OP_*``) for an *accumulator machine*: ``acc`` holds the value on top, loads
push ``acc`` onto the member's stack, an operator whose operand is a leaf (a parameter, a
state, a register) reads it directly, and a repeated sub-expression is computed once and
read back from a register (:class:`.codegen._Emitter`: every operation of the expression is
performed once, with the same operands in the same order, so the value is bit-identical to a
plain postfix evaluation). Each group of members shares one program and reads, per member
``r``, its index row ``it[io + r * stride :]`` = ``out, subsystem, states of its state
slots..., places of its trig-table reads...`` and its parameters ``ft[fo + r * n_params :]``.
The scratch ``stk`` holds first the *trig table* (every ``sin x_k``/``cos x_k`` a psi program
reads, computed once per call by :func:`_trig_table`), then one slice of ``depth`` slots per
member (its stack, then its registers: the members of a group may run in parallel in the
driver's twins); its last ``members + 2`` slots are the driver's phi cache (``_phi``).
The dispatch is one flat ``if`` chain over every opcode. ``psi_all`` and ``phi_all`` are
real calls, each compiled once for the engine (``psi_all_par`` is the parallel twin of
``psi_all``): inlined at each of the engine's RHS sites, the machine cost more compile time
than a call costs at run time.
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names this source uses of the contract and the earlier sources
    from .contract import (
        META_DEPTH,
        META_FO,
        META_IO,
        META_KIND,
        META_KIND_COS,
        META_KIND_PROGRAM,
        META_KIND_SIN,
        META_MEMBERS,
        META_NOPS,
        META_NPARAMS,
        META_PO,
        META_STRIDE,
        OP_ABS,
        OP_ACC_ADD_P,
        OP_ACC_ADD_R,
        OP_ACC_ADD_X,
        OP_ACC_DIV_P,
        OP_ACC_DIV_R,
        OP_ACC_DIV_X,
        OP_ACC_MUL_P,
        OP_ACC_MUL_R,
        OP_ACC_MUL_X,
        OP_ACC_SUB_P,
        OP_ACC_SUB_R,
        OP_ACC_SUB_X,
        OP_ATAN,
        OP_COS,
        OP_COSH,
        OP_CUBE,
        OP_EXP,
        OP_LOG,
        OP_NEG,
        OP_P_ADD_ACC,
        OP_P_DIV_ACC,
        OP_P_MUL_ACC,
        OP_P_SUB_ACC,
        OP_PUSH_INPUT,
        OP_PUSH_P,
        OP_PUSH_R,
        OP_PUSH_TIME,
        OP_PUSH_TRIG,
        OP_PUSH_X,
        OP_QUART,
        OP_R_ADD_ACC,
        OP_R_DIV_ACC,
        OP_R_MUL_ACC,
        OP_R_SUB_ACC,
        OP_SIN,
        OP_SINH,
        OP_SQR,
        OP_SQRT,
        OP_STK_ADD_ACC,
        OP_STK_ATAN2_ACC,
        OP_STK_DIV_ACC,
        OP_STK_MAX_ACC,
        OP_STK_MIN_ACC,
        OP_STK_MUL_ACC,
        OP_STK_POW_ACC,
        OP_STK_SUB_ACC,
        OP_STORE,
        OP_TAN,
        OP_TANH,
        OP_X_ADD_ACC,
        OP_X_DIV_ACC,
        OP_X_MUL_ACC,
        OP_X_SUB_ACC,
        ROW_OUT,
        ROW_STATES,
        ROW_SUB,
        TRIG_PLACE,
        TRIG_STATE,
    )
    from .head_src import _inline, _jit, _jit_leaf, _pow, _sign, math, np, prange


@_inline
def _run_program(t, x, u, it, ft, po, n_ops, k, q, stk, sb):
    """Value of the program at ``it[po:]`` for the member whose index row starts at ``k`` and
    parameters at ``q``, on the slice starting at ``stk[sb]``."""
    sp = sb
    acc = 0.0
    kx = k + ROW_STATES  # the member's state slots
    end = po + 2 * n_ops
    c = po
    while c < end:
        op = it[c]
        a = it[c + 1]
        c += 2
        # one flat dispatch; the operators of the shipped examples and the ring first
        if op == OP_P_MUL_ACC:
            acc = ft[q + a] * acc
        elif op == OP_STK_MUL_ACC:
            sp -= 1
            acc = stk[sp] * acc
        elif op == OP_STK_ADD_ACC:
            sp -= 1
            acc = stk[sp] + acc
        elif op == OP_PUSH_P:
            stk[sp] = acc
            sp += 1
            acc = ft[q + a]
        elif op == OP_PUSH_TRIG:
            stk[sp] = acc
            sp += 1
            acc = stk[it[kx + a]]
        elif op == OP_PUSH_X:
            stk[sp] = acc
            sp += 1
            acc = x[it[kx + a]]
        elif op == OP_ACC_MUL_X:
            acc = acc * x[it[kx + a]]
        elif op == OP_PUSH_TIME:
            stk[sp] = acc
            sp += 1
            acc = t
        elif op == OP_P_ADD_ACC:
            acc = ft[q + a] + acc
        elif op == OP_ACC_MUL_P:
            acc = acc * ft[q + a]
        elif op == OP_ACC_ADD_P:
            acc = acc + ft[q + a]
        elif op == OP_STORE:
            stk[sb + a] = acc
        elif op == OP_R_MUL_ACC:
            acc = stk[sb + a] * acc
        elif op == OP_STK_SUB_ACC:
            sp -= 1
            acc = stk[sp] - acc
        elif op == OP_ACC_SUB_R:
            acc = acc - stk[sb + a]
        elif op == OP_SIN:
            acc = math.sin(acc)
        elif op == OP_COS:
            acc = math.cos(acc)
        elif op == OP_SQR:
            acc = acc * acc
        elif op == OP_X_MUL_ACC:
            acc = x[it[kx + a]] * acc
        elif op == OP_PUSH_R:
            stk[sp] = acc
            sp += 1
            acc = stk[sb + a]
        elif op == OP_PUSH_INPUT:
            stk[sp] = acc
            sp += 1
            acc = u[it[k + ROW_SUB]]
        elif op == OP_ACC_SUB_P:
            acc = acc - ft[q + a]
        elif op == OP_ACC_DIV_P:
            acc = acc / ft[q + a]
        elif op == OP_ACC_ADD_X:
            acc = acc + x[it[kx + a]]
        elif op == OP_ACC_SUB_X:
            acc = acc - x[it[kx + a]]
        elif op == OP_ACC_DIV_X:
            acc = acc / x[it[kx + a]]
        elif op == OP_ACC_ADD_R:
            acc = acc + stk[sb + a]
        elif op == OP_ACC_MUL_R:
            acc = acc * stk[sb + a]
        elif op == OP_ACC_DIV_R:
            acc = acc / stk[sb + a]
        elif op == OP_P_SUB_ACC:
            acc = ft[q + a] - acc
        elif op == OP_P_DIV_ACC:
            acc = ft[q + a] / acc
        elif op == OP_X_ADD_ACC:
            acc = x[it[kx + a]] + acc
        elif op == OP_X_SUB_ACC:
            acc = x[it[kx + a]] - acc
        elif op == OP_X_DIV_ACC:
            acc = x[it[kx + a]] / acc
        elif op == OP_R_ADD_ACC:
            acc = stk[sb + a] + acc
        elif op == OP_R_SUB_ACC:
            acc = stk[sb + a] - acc
        elif op == OP_R_DIV_ACC:
            acc = stk[sb + a] / acc
        elif op == OP_STK_DIV_ACC:
            sp -= 1
            acc = stk[sp] / acc
        elif op == OP_STK_POW_ACC:
            sp -= 1
            acc = _pow(stk[sp], acc)
        elif op == OP_STK_ATAN2_ACC:
            sp -= 1
            acc = math.atan2(stk[sp], acc)
        elif op == OP_STK_MIN_ACC:
            sp -= 1
            acc = min(stk[sp], acc)
        elif op == OP_STK_MAX_ACC:
            sp -= 1
            acc = max(stk[sp], acc)
        elif op == OP_CUBE:
            acc = acc * acc * acc
        elif op == OP_QUART:
            acc = (acc * acc) * (acc * acc)
        elif op == OP_NEG:
            acc = -acc
        elif op == OP_TAN:
            acc = math.tan(acc)
        elif op == OP_EXP:
            acc = math.exp(acc)
        elif op == OP_LOG:
            acc = math.log(acc)
        elif op == OP_SQRT:
            acc = math.sqrt(acc)
        elif op == OP_ABS:
            acc = abs(acc)
        elif op == OP_TANH:
            acc = math.tanh(acc)
        elif op == OP_SINH:
            acc = math.sinh(acc)
        elif op == OP_COSH:
            acc = math.cosh(acc)
        elif op == OP_ATAN:
            acc = math.atan(acc)
        else:  # sign
            acc = _sign(acc)

    return acc


@_inline
def _trig_table(x, it, meta, stk):
    """The sines and cosines of states the programs read (``stk[place]``); returns the size
    of the table, where the members' slices start."""
    base = 0
    for s in range(meta.shape[0]):
        M, io, stride = meta[s, META_MEMBERS], meta[s, META_IO], meta[s, META_STRIDE]
        kind = meta[s, META_KIND]
        if kind == META_KIND_SIN:
            for r in prange(M):
                k = io + r * stride
                stk[it[k + TRIG_PLACE]] = math.sin(x[it[k + TRIG_STATE]])
        elif kind == META_KIND_COS:
            for r in prange(M):
                k = io + r * stride
                stk[it[k + TRIG_PLACE]] = math.cos(x[it[k + TRIG_STATE]])
        else:
            break  # the table comes first
        base += M
    return base


@_jit_leaf
def psi_all(t, x, u, out, it, ft, meta, stk):
    """``out[k] = psi_k(t, x, u)`` for every member of every group (overwrites ``out``);
    ``stk`` holds the trig table and a slice for every member of the largest group
    (``PlantTables.stack_size``)."""
    base = _trig_table(x, it, meta, stk)
    for s in range(meta.shape[0]):
        if meta[s, META_KIND] != META_KIND_PROGRAM:
            continue
        M, io, stride = meta[s, META_MEMBERS], meta[s, META_IO], meta[s, META_STRIDE]
        fo, npar, po = meta[s, META_FO], meta[s, META_NPARAMS], meta[s, META_PO]
        n_ops, depth = meta[s, META_NOPS], meta[s, META_DEPTH]
        const = n_ops == 1 and it[po] == OP_PUSH_P  # one parameter (psi_{i,1} = 0 ...): no program
        a = it[po + 1]
        for r in prange(M):  # parallel in the twin psi_all_par
            k = io + r * stride
            q = fo + r * npar
            if const:
                out[it[k + ROW_OUT]] = ft[q + a]
            else:
                out[it[k + ROW_OUT]] = _run_program(
                    t, x, u, it, ft, po, n_ops, k, q, stk, base + r * depth
                )


@_jit_leaf
def phi_all(t, phi, it, ft, meta, stk):
    """``phi[i] = phi_i(t)`` for every subsystem (its program reads ``t`` and numbers only).

    A real call, compiled once for the engine: the machine inlined at each of the driver's
    phi sites (the RHS, the outputs, the initial state, the sampled loop) cost more compile
    time than the call costs at run time. Its loop over members runs on every core in the
    twin ``phi_all_par`` (a ring of 10^4 subsystems: 20,000 sines a call)."""
    for s in range(meta.shape[0]):
        M, io, stride = meta[s, META_MEMBERS], meta[s, META_IO], meta[s, META_STRIDE]
        fo, npar, po = meta[s, META_FO], meta[s, META_NPARAMS], meta[s, META_PO]
        n_ops, depth = meta[s, META_NOPS], meta[s, META_DEPTH]
        for r in prange(M):
            k = io + r * stride
            q = fo + r * npar
            phi[it[k + ROW_OUT]] = _run_program(
                t, phi, phi, it, ft, po, n_ops, k, q, stk, r * depth
            )


@_jit
def _psi_call(t, x, u, out, it, ft, meta):
    """:func:`psi_all` behind a real call (tests of the evaluator)."""
    table = 0
    for s in range(meta.shape[0]):
        if meta[s, META_KIND] != META_KIND_PROGRAM:
            table += meta[s, META_MEMBERS]
    psi_all(
        t,
        x,
        u,
        out,
        it,
        ft,
        meta,
        np.empty(table + max(1, (meta[:, META_MEMBERS] * meta[:, META_DEPTH]).max())),
    )
