"""Where a recording's cube starts: ``dpkit record --starts random|even``.

``random`` (the default) leaves the start to the env's reset, uniform over the start
region from the episode seed, as evaluation episodes draw theirs. ``even`` spreads the
starts of a recording over the region: attempt ``i`` starts at point ``i + 1`` of the
2-D Halton sequence (bases 2 and 3), shifted modulo 1 by an offset drawn from the
recording's seed (a Cranley–Patterson rotation, so two seeds give two even sets), then
scaled to ``start_x`` × ``start_y``. The first n points of a Halton sequence leave no
large part of the square thin, where n uniform draws can (the state goal's 199 starts put
33 in the band y < -0.2, where its width gives 43: docs/policy.md), and a store appended
to later continues the same sequence. The cube's yaw and everything else
still come from the episode seed.
"""

from __future__ import annotations

import numpy as np

STARTS = ("random", "even")


def radical_inverse(index: int, base: int) -> float:
    """The van der Corput point of ``index`` in ``base`` (digits mirrored behind the point)."""
    value, scale = 0.0, 1.0 / base
    while index > 0:
        index, digit = divmod(index, base)
        value += digit * scale
        scale /= base
    return value


def even_start(seed: int, index: int, start_x: tuple[float, float],
               start_y: tuple[float, float]) -> tuple[float, float]:
    """The cube's (x, y) start of attempt ``index`` of an ``even`` recording seeded ``seed``."""
    shift = np.random.default_rng([int(seed), 0x5747]).random(2)
    u = (radical_inverse(index + 1, 2) + shift[0]) % 1.0
    v = (radical_inverse(index + 1, 3) + shift[1]) % 1.0
    return (float(start_x[0] + u * (start_x[1] - start_x[0])), float(start_y[0] + v * (start_y[1] - start_y[0])))
