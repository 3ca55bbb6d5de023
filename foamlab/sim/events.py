"""Film rupture and new bubbles (§4.5), drawn in simulated time from one seeded generator.

- Rupture: over a step of length h each bubble is removed with probability ``1 - exp(-rate h)``,
  so bubbles rupture independently at ``rupture_rate`` per second.
- Sources: each adds ``Poisson(rate h)`` bubbles in a step, uniformly inside its box, with radii
  normal(``radius_mean``, ``radius_std``) clipped to ``[radius_min, radius_max]``.

New bubbles get fresh ids (one more than the largest id ever used) and zero velocity.
"""

from __future__ import annotations

import numpy as np

from ..scene import sample_radii


def rupture_mask(rng: np.random.Generator, n: int, rate: float, h: float) -> np.ndarray:
    """Which of ``n`` bubbles survive a step of length ``h`` (True = kept)."""
    return rng.random(n) >= -np.expm1(-rate * h)


def new_bubbles(rng: np.random.Generator, sources, rate_scale: float, h: float):
    """(positions (M, 3), radii (M,)) born in a step of length ``h`` from every source."""
    pos, rad = [np.zeros((0, 3))], [np.zeros(0)]
    for s in sources:
        m = int(rng.poisson(s.rate * rate_scale * h))
        if m == 0:
            continue
        lo, hi = np.asarray(s.box[0], float), np.asarray(s.box[1], float)
        pos.append(lo + rng.random((m, 3)) * (hi - lo))
        rad.append(sample_radii(rng, m, s.radius_mean, s.radius_std, s.radius_min, s.radius_max))
    return np.concatenate(pos), np.concatenate(rad)
