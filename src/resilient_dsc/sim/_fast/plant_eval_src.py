# ruff: noqa: F821
"""The plant's psi_{i,j} and phi_i(t) of (1), evaluated from their programs (source text).

Like ``driver_src.py`` this file is *never imported*: :mod:`.modules` puts its text into the
one engine module, before the driver, which calls ``psi_all`` and ``phi_all``. Nothing here
depends on a plant: a plant is its tables (:class:`~.codegen.PlantTables`), so a new plant, a
new expression shape or a changed number compiles nothing.

A program is a flat run of ``(opcode, argument)`` pairs in postfix order (numbers in
:data:`.codegen.OPCODES`); each group of members shares one program and reads, per member
``r``, its index row ``it[io + r * stride :]`` = ``out, subsystem, own offset, foreign first
states...`` and its parameters ``ft[fo + r * n_params :]``. Every member evaluates on its own
slice of one stack (so the members of a group may run in parallel in the driver's twins).
"""


@_inline
def _run_program(t, x, u, it, ft, po, n_ops, k, q, stk, sb):
    """Value of the program at ``it[po:]`` for the member whose index row starts at ``k`` and
    parameters at ``q``, on the stack slice starting at ``stk[sb]``."""
    sp = sb
    end = po + 2 * n_ops
    c = po
    while c < end:
        op = it[c]
        a = it[c + 1]
        c += 2
        if op == 5:  # the most frequent first: parameters, own states, products, sums
            stk[sp] = ft[q + a]
            sp += 1
        elif op == 3:
            stk[sp] = x[it[k] + a]
            sp += 1
        elif op == 12:
            sp -= 1
            stk[sp - 1] = stk[sp - 1] * stk[sp]
        elif op == 10:
            sp -= 1
            stk[sp - 1] = stk[sp - 1] + stk[sp]
        elif op == 2:
            stk[sp] = x[it[k + 2]]
            sp += 1
        elif op == 4:
            stk[sp] = x[it[k + 3 + a]]
            sp += 1
        elif op == 11:
            sp -= 1
            stk[sp - 1] = stk[sp - 1] - stk[sp]
        elif op == 20:
            stk[sp - 1] = math.sin(stk[sp - 1])
        elif op == 0:
            stk[sp] = t
            sp += 1
        elif op == 1:
            stk[sp] = u[it[k + 1]]
            sp += 1
        elif op == 13:
            sp -= 1
            stk[sp - 1] = stk[sp - 1] / stk[sp]
        elif op == 15:
            w = stk[sp - 1]
            stk[sp - 1] = w * w
        elif op == 18:
            stk[sp - 1] = -stk[sp - 1]
        elif op == 21:
            stk[sp - 1] = math.cos(stk[sp - 1])
        else:
            v, sp = _rare_op(op, stk, sp)
            stk[sp - 1] = v
    return stk[sb]


@_inline
def _rare_op(op, stk, sp):
    """The less frequent operators: ``(value on top, new stack pointer)``."""
    if op == 14 or (op >= 31 and op <= 33):  # two operands
        sp -= 1
        r = stk[sp]
        left = stk[sp - 1]
        if op == 14:
            return _pow(left, r), sp
        if op == 31:
            return math.atan2(left, r), sp
        if op == 32:
            return min(left, r), sp
        return max(left, r), sp
    w = stk[sp - 1]
    if op == 16:
        v = w * w * w
    elif op == 17:
        v = (w * w) * (w * w)
    elif op == 22:
        v = math.tan(w)
    elif op == 23:
        v = math.exp(w)
    elif op == 24:
        v = math.log(w)
    elif op == 25:
        v = math.sqrt(w)
    elif op == 26:
        v = abs(w)
    elif op == 27:
        v = math.tanh(w)
    elif op == 28:
        v = math.sinh(w)
    elif op == 29:
        v = math.cosh(w)
    elif op == 30:
        v = math.atan(w)
    else:
        v = _sign(w)
    return v, sp


@_inline
def psi_all(t, x, u, out, it, ft, meta, stk):
    """``out[k] = psi_k(t, x, u)`` for every member of every group (overwrites ``out``);
    ``stk`` holds a stack slice for every member of the largest group
    (``PlantTables.stack_size``)."""
    for s in range(meta.shape[0]):
        M, io, stride, fo, npar, po, n_ops, depth = meta[s]
        for r in prange(M):  # parallel in the *_par twins
            k = io + r * stride
            out[it[k]] = _run_program(t, x, u, it, ft, po, n_ops, k, fo + r * npar, stk, r * depth)


@_inline
def phi_all(t, phi, it, ft, meta, stk):
    """``phi[i] = phi_i(t)`` for every subsystem (its program reads ``t`` and numbers only)."""
    for s in range(meta.shape[0]):
        M, io, stride, fo, npar, po, n_ops, depth = meta[s]
        for r in prange(M):
            k = io + r * stride
            q = fo + r * npar
            phi[it[k]] = _run_program(t, phi, phi, it, ft, po, n_ops, k, q, stk, r * depth)


@_jit
def _psi_call(t, x, u, out, it, ft, meta):
    """:func:`psi_all` behind a real call (tests of the evaluator)."""
    psi_all(t, x, u, out, it, ft, meta, np.empty(max(1, (meta[:, 0] * meta[:, 7]).max())))
