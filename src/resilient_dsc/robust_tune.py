"""``tune`` with its loop closed: the gain search of :mod:`.tune` with the falsifier of
:mod:`.falsify` between rounds (a ``[falsify]`` table). A layer above both, so ``tune`` never
imports the package that imports it."""

from __future__ import annotations

from .falsify.rounds import falsify_round
from .tune.api import TuneResult
from .tune.api import tune as _tune


def tune(spec, *, out, **options) -> TuneResult:
    kw = {"falsifier": falsify_round, **options}
    return _tune(spec, out=out, **kw)


tune.__doc__ = _tune.__doc__
