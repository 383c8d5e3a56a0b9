"""``tune`` with its loop closed: the gain search of :mod:`.tuning` with the falsifier of
:mod:`.falsification` between rounds (a ``[falsify]`` table). A layer above both, so ``tune`` never
imports the package that imports it."""

from __future__ import annotations

from .falsification.rounds import falsify_round
from .tuning.api import TuneResult
from .tuning.api import tune as _tune


def tune(spec, *, out, **options) -> TuneResult:
    kw = {"falsifier": falsify_round, **options}
    return _tune(spec, out=out, **kw)


tune.__doc__ = _tune.__doc__
