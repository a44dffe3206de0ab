"""Selection that scales to large databases gives what the straightforward sort gives."""

from __future__ import annotations

import numpy as np

from synthesis.database import nearest


def test_nearest_is_the_stable_sort_cut_to_k():
    rng = np.random.default_rng(0)
    for n in (1, 5, 40, 10_000):
        for distances in (rng.random(n), rng.integers(0, 4, n).astype(float)):  # ties at the k-th distance
            distances[rng.random(n) < 0.05] = np.nan
            for k in (0, 1, 5, 24, n, n + 3):
                assert np.array_equal(nearest(distances, k), np.argsort(distances, kind="stable")[:k])
