"""Sensor and actuator models of one subsystem: noise, quantisation, saturation.

Measurement chain at each sample ``t_k`` of subsystem ``i`` (ADC order: the noisy analog value
is quantised)::

    y_meas_{i,k} = Q( phi_i(t_k) x_{i,1}(t_k) + n_{i,k} ),     Q(v) = q * round(v / q)

Actuator: the applied input is ``sat(u) = clip(u, -u_max, u_max)``. The controller's own
observer keeps the *commanded* ``u`` of its law (the law functions are used unchanged; no
anti-windup), so saturation is a plant-side effect the controller does not know about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

NOISE_KINDS = ("white", "colored")


@dataclass(frozen=True)
class NoiseModel:
    """Additive measurement noise ``n_{i,k}``.

    * ``white``: independent ``N(0, std^2)`` per sample;
    * ``colored``: first-order Gauss-Markov process with time constant ``tau``, sampled exactly:
      ``n_{k+1} = a n_k + sqrt(1 - a^2) std w_k``, ``a = exp(-Ts / tau)``, ``w_k ~ N(0, 1)``,
      ``n_0 ~ N(0, std^2)`` (stationary: every sample has standard deviation ``std``).
    """

    std: float  #: standard deviation of n_{i,k} (units of y_i)
    seed: int = 0  #: seed of this subsystem's generator (reproducible runs)
    kind: str = "white"  #: "white" or "colored"
    tau: float | None = None  #: correlation time of "colored" noise, s

    def __post_init__(self) -> None:
        if not (math.isfinite(self.std) and self.std >= 0):
            raise ValueError(f"std: must be a finite number >= 0, got {self.std}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: must be an integer >= 0, got {self.seed!r}")
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"kind: must be one of {', '.join(NOISE_KINDS)}, got {self.kind!r}")
        if self.kind == "colored":
            if self.tau is None or not (math.isfinite(self.tau) and self.tau > 0):
                raise ValueError(
                    f"tau: colored noise needs a time constant tau > 0 s, got {self.tau}"
                )
        elif self.tau is not None:
            raise ValueError(
                'tau: only colored noise has a time constant; remove tau or set kind = "colored"'
            )

    def sequence(self, count: int, Ts: float) -> np.ndarray:
        """The first ``count`` noise samples at period ``Ts`` (deterministic given ``seed``)."""
        rng = np.random.default_rng(self.seed)
        w = rng.standard_normal(count)
        if self.kind == "white" or count == 0:
            return self.std * w
        a = math.exp(-Ts / self.tau)
        c = math.sqrt(1.0 - a * a)
        out = np.empty(count)
        n = self.std * w[0]
        out[0] = n
        for k in range(1, count):
            n = a * n + c * self.std * w[k]
            out[k] = n
        return out


@dataclass(frozen=True)
class SensorModel:
    """What subsystem ``i``'s sensor does to ``y_i`` at each sample."""

    noise: NoiseModel | None = None  #: additive noise (None: none)
    quantum: float | None = None  #: quantisation step q > 0 (None: exact)

    def __post_init__(self) -> None:
        if self.quantum is not None and not (math.isfinite(self.quantum) and self.quantum > 0):
            raise ValueError(f"quantum: must be > 0, got {self.quantum}")

    @property
    def ideal(self) -> bool:
        return (self.noise is None or self.noise.std == 0) and self.quantum is None

    def measure(self, y: float, noise: float) -> float:
        """``Q(y + noise)``: round to the nearest multiple of ``quantum`` (half to even)."""
        v = y + noise
        if self.quantum is not None:
            v = self.quantum * round(v / self.quantum)
        return v


@dataclass(frozen=True)
class ActuatorModel:
    """Input saturation ``|u_i| <= u_max``."""

    u_max: float = math.inf  #: saturation level (inf: none)

    def __post_init__(self) -> None:
        if math.isnan(self.u_max) or not self.u_max > 0:
            raise ValueError(f"u_max: must be > 0 (inf for no limit), got {self.u_max}")

    @property
    def ideal(self) -> bool:
        return math.isinf(self.u_max)

    def apply(self, u: float) -> float:
        """``clip(u, -u_max, u_max)``."""
        m = self.u_max
        return m if u > m else (-m if u < -m else u)
