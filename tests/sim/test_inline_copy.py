"""The inliner's block copy: one scope copy per IR copy, never a block shared by two copies."""

from __future__ import annotations

import math

import pytest

numba = pytest.importorskip("numba")

from numba.core import inline_closurecall, ir  # noqa: E402

from resilient_dsc.sim._fast import inline_copy  # noqa: E402
from resilient_dsc.sim._fast.modules import engine_module  # noqa: E402


def _ir_blocks(n_blocks: int, n_vars: int) -> list[ir.Block]:
    """``n_blocks`` blocks of one function: one scope of ``n_vars`` variables, as Numba builds."""
    loc = ir.Loc("f.py", 1)
    scope = ir.Scope(None, loc)
    names = [scope.define(f"v{k}", loc) for k in range(n_vars)]
    blocks = []
    for b in range(n_blocks):
        block = ir.Block(scope, loc)
        block.append(ir.Assign(ir.Const(float(b), loc), names[b % n_vars], loc))
        block.append(ir.Jump(b + 1, loc))
        blocks.append(block)
    return blocks


def test_the_blocks_of_one_copy_share_one_copied_scope():
    blocks = _ir_blocks(5, 40)
    shim = inline_copy._SharedScopeCopy()
    copies = [shim.deepcopy(b) for b in blocks]
    scopes = {id(c.scope) for c in copies}
    assert len(scopes) == 1 and copies[0].scope is not blocks[0].scope
    assert copies[0].scope.localvars._con.keys() == blocks[0].scope.localvars._con.keys()
    # the copied variables belong to the copied scope, and the copies are true copies
    assert copies[0].body[0].target.scope is copies[0].scope
    for b, c in zip(blocks, copies, strict=True):
        assert c is not b and c.body[0] is not b.body[0]
        assert c.body[0].value.value == b.body[0].value.value


def test_copying_the_same_ir_again_shares_nothing_with_the_first_copy():
    blocks = _ir_blocks(3, 4)
    shim = inline_copy._SharedScopeCopy()
    first = [shim.deepcopy(b) for b in blocks]
    again = [shim.deepcopy(b) for b in blocks]
    for a, b in zip(first, again, strict=True):
        assert a is not b and a.body[0] is not b.body[0]
    assert first[0].scope is not again[0].scope
    # a copy of the copy (what the inliner keeps as the unmutated original) is its own too
    third = [shim.deepcopy(b) for b in first]
    assert third[0].scope is not first[0].scope and third[0] is not first[0]


def test_other_objects_and_an_explicit_memo_copy_as_copy_deepcopy_does():
    shim = inline_copy._SharedScopeCopy()
    data = {"a": [1.0, [2.0]]}
    out = shim.deepcopy(data)
    assert out == data and out["a"] is not data["a"]
    memo: dict = {}
    block = _ir_blocks(1, 2)[0]
    assert shim.deepcopy(block, memo) is memo[id(block)]


def test_the_engine_installs_it_and_nested_inlining_still_computes_the_same():
    engine_module()
    assert inline_copy.installed() and isinstance(
        inline_closurecall.copy, inline_copy._SharedScopeCopy
    )
    inline_copy.install()  # idempotent
    assert inline_copy.installed()

    @numba.njit(inline="always")
    def leaf(x):
        y = x * x
        if y > 2.0:
            y = math.sqrt(y)
        return y + 1.0

    @numba.njit(inline="always")
    def middle(x):
        return leaf(x) + leaf(x + 1.0) * leaf(x - 1.0)

    @numba.njit
    def top(x):
        s = 0.0
        for k in range(4):
            s += middle(x + k) - leaf(s * 1e-3)
        return s

    def plain(x):
        def lf(v):
            y = v * v
            return (math.sqrt(y) if y > 2.0 else y) + 1.0

        s = 0.0
        for k in range(4):
            v = x + k
            s += lf(v) + lf(v + 1.0) * lf(v - 1.0) - lf(s * 1e-3)
        return s

    for x in (-3.0, 0.1, 0.7, 2.5):
        assert top(x) == plain(x)
