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
        if op < 10:  # loads
            a = it[c + 1]
            if op == 5:
                v = ft[q + a]
            elif op == 3:
                v = x[it[k] + a]
            elif op == 2:
                v = x[it[k + 2]]
            elif op == 4:
                v = x[it[k + 3 + a]]
            elif op == 1:
                v = u[it[k + 1]]
            else:
                v = t
            stk[sp] = v
            sp += 1
        elif op < 15:  # binary operators
            sp -= 1
            r = stk[sp]
            left = stk[sp - 1]
            if op == 12:
                v = left * r
            elif op == 10:
                v = left + r
            elif op == 11:
                v = left - r
            elif op == 13:
                v = left / r
            else:
                v = _pow(left, r)
            stk[sp - 1] = v
        elif op < 20:  # unary operators, in place
            w = stk[sp - 1]
            if op == 15:
                v = w * w
            elif op == 18:
                v = -w
            elif op == 16:
                v = w * w * w
            else:
                v = (w * w) * (w * w)
            stk[sp - 1] = v
        elif op >= 31 and op <= 33:  # functions of two arguments
            sp -= 1
            r = stk[sp]
            left = stk[sp - 1]
            if op == 31:
                v = math.atan2(left, r)
            elif op == 32:
                v = min(left, r)
            else:
                v = max(left, r)
            stk[sp - 1] = v
        else:  # functions of one argument, in place
            w = stk[sp - 1]
            if op == 20:
                v = math.sin(w)
            elif op == 21:
                v = math.cos(w)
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
            stk[sp - 1] = v
        c += 2
    return stk[sb]


@_inline
def _stack_size(meta):
    """Stack slots for every member of the largest group at once."""
    size = 1
    for s in range(meta.shape[0]):
        size = max(size, meta[s, 0] * meta[s, 7])
    return size


@_inline
def psi_all(t, x, u, out, it, ft, meta):
    """``out[k] = psi_k(t, x, u)`` for every member of every group (overwrites ``out``)."""
    stk = np.empty(_stack_size(meta))
    for s in range(meta.shape[0]):
        M, io, stride, fo, npar, po, n_ops, depth = meta[s]
        for r in prange(M):  # parallel in the *_par twins
            k = io + r * stride
            out[it[k]] = _run_program(t, x, u, it, ft, po, n_ops, k, fo + r * npar, stk, r * depth)


@_inline
def phi_all(t, phi, it, ft, meta):
    """``phi[i] = phi_i(t)`` for every subsystem (its program reads ``t`` and numbers only)."""
    stk = np.empty(_stack_size(meta))
    for s in range(meta.shape[0]):
        M, io, stride, fo, npar, po, n_ops, depth = meta[s]
        for r in prange(M):
            k = io + r * stride
            q = fo + r * npar
            phi[it[k]] = _run_program(t, phi, phi, it, ft, po, n_ops, k, q, stk, r * depth)


@_jit
def _psi_call(t, x, u, out, it, ft, meta):
    """:func:`psi_all` behind a real call (tests of the evaluator)."""
    psi_all(t, x, u, out, it, ft, meta)
