"""Statistics of success rates: Wilson intervals, the two-proportion z-test, a paired permutation test over
shared initial states, a bootstrap over training seeds and the episodes needed for a given gain."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

_NORMAL = NormalDist()


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a binomial proportion; ``(0, 1)`` for ``n == 0``."""
    if n == 0:
        return 0.0, 1.0
    z = _NORMAL.inv_cdf(0.5 + confidence / 2)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def two_proportion_z_test(s1: int, n1: int, s2: int, n2: int) -> tuple[float, float]:
    """``(z, two-sided p)`` of H0 ``p1 == p2`` with the pooled variance; ``(0, 1)`` when it is 0."""
    pooled = (s1 + s2) / (n1 + n2)
    se = math.sqrt(pooled * (1 - pooled) * (1 / n1 + 1 / n2))
    if se == 0:
        return 0.0, 1.0
    z = (s1 / n1 - s2 / n2) / se
    return z, 2 * (1 - _NORMAL.cdf(abs(z)))


def paired_permutation_p(a: np.ndarray, b: np.ndarray, rounds: int = 20_000, seed: int = 0) -> float:
    """Two-sided p of H0 "no difference" for paired 0/1 outcomes ``a[i]``, ``b[i]`` (same initial state and
    training seed): the sign of each pair's difference flipped at random (exact when few pairs differ)."""
    diff = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    nonzero = diff[diff != 0]
    observed = abs(nonzero.sum())
    if nonzero.size == 0:
        return 1.0
    if nonzero.size <= 16:
        signs = ((np.arange(2**nonzero.size)[:, None] >> np.arange(nonzero.size)) & 1) * 2 - 1
        sums = np.abs(signs @ np.abs(nonzero))
        return float(np.mean(sums >= observed - 1e-12))
    rng = np.random.default_rng(seed)
    signs = rng.choice([-1.0, 1.0], size=(rounds, nonzero.size))
    sums = np.abs(signs @ np.abs(nonzero))
    return float((np.sum(sums >= observed - 1e-12) + 1) / (rounds + 1))


def seed_bootstrap_interval(
    rates_a: np.ndarray, rates_b: np.ndarray, rounds: int = 10_000, seed: int = 0
) -> tuple[float, float]:
    """95% percentile interval of ``mean(rates_a) - mean(rates_b)`` resampling training seeds (per-seed
    success rates of two conditions, resampled independently): the seed-to-seed variance in the gap."""
    rng = np.random.default_rng(seed)
    a, b = np.asarray(rates_a, dtype=np.float64), np.asarray(rates_b, dtype=np.float64)
    means_a = a[rng.integers(0, a.size, (rounds, a.size))].mean(axis=1)
    means_b = b[rng.integers(0, b.size, (rounds, b.size))].mean(axis=1)
    low, high = np.percentile(means_a - means_b, [2.5, 97.5])
    return float(low), float(high)


def episodes_for_gain(base_rate: float, gain: float = 0.10, alpha: float = 0.05, power: float = 0.8) -> int:
    """Episodes per condition for a two-sided two-proportion z-test at ``alpha`` to detect ``base_rate`` ->
    ``base_rate + gain`` with probability ``power`` (normal approximation, independent samples)."""
    p1, p2 = base_rate, min(base_rate + gain, 1.0)
    mean = (p1 + p2) / 2
    z_alpha, z_power = _NORMAL.inv_cdf(1 - alpha / 2), _NORMAL.inv_cdf(power)
    numerator = z_alpha * math.sqrt(2 * mean * (1 - mean)) + z_power * math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))
    return math.ceil((numerator / (p2 - p1)) ** 2)
