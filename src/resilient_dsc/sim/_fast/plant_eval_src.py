# ruff: noqa: F821
"""The plant's psi_{i,j} and phi_i(t) of (1), evaluated from their programs (source text).

Like ``driver_src.py`` this file is *never imported*: :mod:`.modules` puts its text into the
one engine module, before the driver, which calls ``psi_all`` and ``phi_all``. Nothing here
depends on a plant: a plant is its tables (:class:`~.codegen.PlantTables`), so a new plant, a
new expression shape or a changed number compiles nothing.

A program is a flat run of ``(opcode, argument)`` pairs (numbers in
:data:`.codegen.OPCODES`) for an *accumulator machine*: ``acc`` holds the value on top, loads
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
The dispatch is one flat ``if`` chain over every opcode, inlined where ``psi_all`` is (the
RHS); ``phi_all`` is a real call, compiled once.
"""


@_inline
def _run_program(t, x, u, it, ft, po, n_ops, k, q, stk, sb):
    """Value of the program at ``it[po:]`` for the member whose index row starts at ``k`` and
    parameters at ``q``, on the slice starting at ``stk[sb]``."""
    sp = sb
    acc = 0.0
    kx = k + 2  # the member's state slots
    end = po + 2 * n_ops
    c = po
    while c < end:
        op = it[c]
        a = it[c + 1]
        c += 2
        # one flat dispatch; the operators of the shipped examples and the ring first
        if op == 21:  # P*acc
            acc = ft[q + a] * acc
        elif op == 33:  # stk*acc
            sp -= 1
            acc = stk[sp] * acc
        elif op == 31:  # stk+acc
            sp -= 1
            acc = stk[sp] + acc
        elif op == 0:  # push_P
            stk[sp] = acc
            sp += 1
            acc = ft[q + a]
        elif op == 6:  # push_T
            stk[sp] = acc
            sp += 1
            acc = stk[it[kx + a]]
        elif op == 1:  # push_X
            stk[sp] = acc
            sp += 1
            acc = x[it[kx + a]]
        elif op == 13:  # acc*X
            acc = acc * x[it[kx + a]]
        elif op == 3:  # push_t
            stk[sp] = acc
            sp += 1
            acc = t
        elif op == 19:  # P+acc
            acc = ft[q + a] + acc
        elif op == 9:  # acc*P
            acc = acc * ft[q + a]
        elif op == 7:  # acc+P
            acc = acc + ft[q + a]
        elif op == 5:  # store
            stk[sb + a] = acc
        elif op == 29:  # R*acc
            acc = stk[sb + a] * acc
        elif op == 32:  # stk-acc
            sp -= 1
            acc = stk[sp] - acc
        elif op == 16:  # acc-R
            acc = acc - stk[sb + a]
        elif op == 43:  # sin
            acc = math.sin(acc)
        elif op == 44:  # cos
            acc = math.cos(acc)
        elif op == 39:  # sqr
            acc = acc * acc
        elif op == 25:  # X*acc
            acc = x[it[kx + a]] * acc
        elif op == 2:  # push_R
            stk[sp] = acc
            sp += 1
            acc = stk[sb + a]
        elif op == 4:  # push_u
            stk[sp] = acc
            sp += 1
            acc = u[it[k + 1]]
        elif op == 8:  # acc-P
            acc = acc - ft[q + a]
        elif op == 10:  # acc/P
            acc = acc / ft[q + a]
        elif op == 11:  # acc+X
            acc = acc + x[it[kx + a]]
        elif op == 12:  # acc-X
            acc = acc - x[it[kx + a]]
        elif op == 14:  # acc/X
            acc = acc / x[it[kx + a]]
        elif op == 15:  # acc+R
            acc = acc + stk[sb + a]
        elif op == 17:  # acc*R
            acc = acc * stk[sb + a]
        elif op == 18:  # acc/R
            acc = acc / stk[sb + a]
        elif op == 20:  # P-acc
            acc = ft[q + a] - acc
        elif op == 22:  # P/acc
            acc = ft[q + a] / acc
        elif op == 23:  # X+acc
            acc = x[it[kx + a]] + acc
        elif op == 24:  # X-acc
            acc = x[it[kx + a]] - acc
        elif op == 26:  # X/acc
            acc = x[it[kx + a]] / acc
        elif op == 27:  # R+acc
            acc = stk[sb + a] + acc
        elif op == 28:  # R-acc
            acc = stk[sb + a] - acc
        elif op == 30:  # R/acc
            acc = stk[sb + a] / acc
        elif op == 34:  # stk/acc
            sp -= 1
            acc = stk[sp] / acc
        elif op == 35:  # stkpowacc
            sp -= 1
            acc = _pow(stk[sp], acc)
        elif op == 36:  # stkatan2acc
            sp -= 1
            acc = math.atan2(stk[sp], acc)
        elif op == 37:  # stkminacc
            sp -= 1
            acc = min(stk[sp], acc)
        elif op == 38:  # stkmaxacc
            sp -= 1
            acc = max(stk[sp], acc)
        elif op == 40:  # cube
            acc = acc * acc * acc
        elif op == 41:  # quart
            acc = (acc * acc) * (acc * acc)
        elif op == 42:  # neg
            acc = -acc
        elif op == 45:  # tan
            acc = math.tan(acc)
        elif op == 46:  # exp
            acc = math.exp(acc)
        elif op == 47:  # log
            acc = math.log(acc)
        elif op == 48:  # sqrt
            acc = math.sqrt(acc)
        elif op == 49:  # abs
            acc = abs(acc)
        elif op == 50:  # tanh
            acc = math.tanh(acc)
        elif op == 51:  # sinh
            acc = math.sinh(acc)
        elif op == 52:  # cosh
            acc = math.cosh(acc)
        elif op == 53:  # atan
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
        M, io, stride, kind = meta[s, 0], meta[s, 1], meta[s, 2], meta[s, 8]
        if kind == 1:
            for r in prange(M):
                k = io + r * stride
                stk[it[k]] = math.sin(x[it[k + 1]])
        elif kind == 2:
            for r in prange(M):
                k = io + r * stride
                stk[it[k]] = math.cos(x[it[k + 1]])
        else:
            break  # the table comes first
        base += M
    return base


@_inline
def psi_all(t, x, u, out, it, ft, meta, stk):
    """``out[k] = psi_k(t, x, u)`` for every member of every group (overwrites ``out``);
    ``stk`` holds the trig table and a slice for every member of the largest group
    (``PlantTables.stack_size``)."""
    base = _trig_table(x, it, meta, stk)
    for s in range(meta.shape[0]):
        if meta[s, 8] != 0:
            continue
        M, io, stride, fo, npar = meta[s, 0], meta[s, 1], meta[s, 2], meta[s, 3], meta[s, 4]
        po, n_ops, depth = meta[s, 5], meta[s, 6], meta[s, 7]
        const = n_ops == 1 and it[po] == 0  # one parameter (psi_{i,1} = 0 ...): no program
        a = it[po + 1]
        for r in prange(M):  # parallel in the *_par twins
            k = io + r * stride
            q = fo + r * npar
            if const:
                out[it[k]] = ft[q + a]
            else:
                out[it[k]] = _run_program(t, x, u, it, ft, po, n_ops, k, q, stk, base + r * depth)


@_jit
def phi_all(t, phi, it, ft, meta, stk):
    """``phi[i] = phi_i(t)`` for every subsystem (its program reads ``t`` and numbers only).

    A real call (serial, also in the parallel twins), compiled once for the engine: the
    machine inlined at each of the driver's phi sites (the RHS, the outputs, the initial
    state, the sampled loop) cost more compile time than the call costs at run time."""
    for s in range(meta.shape[0]):
        M, io, stride, fo, npar = meta[s, 0], meta[s, 1], meta[s, 2], meta[s, 3], meta[s, 4]
        po, n_ops, depth = meta[s, 5], meta[s, 6], meta[s, 7]
        for r in prange(M):
            k = io + r * stride
            q = fo + r * npar
            phi[it[k]] = _run_program(t, phi, phi, it, ft, po, n_ops, k, q, stk, r * depth)


@_jit
def _psi_call(t, x, u, out, it, ft, meta):
    """:func:`psi_all` behind a real call (tests of the evaluator)."""
    table = 0
    for s in range(meta.shape[0]):
        if meta[s, 8] != 0:
            table += meta[s, 0]
    psi_all(t, x, u, out, it, ft, meta, np.empty(table + max(1, (meta[:, 0] * meta[:, 7]).max())))
