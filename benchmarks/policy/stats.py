"""Statistics of paired success outcomes (training seeds x shared initial states): Wilson intervals, a seed-level
sign-flip permutation test, a bootstrap over seeds and states, a power simulation modelling both, and a bootstrap
over episodes for the probe."""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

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


def _sign_matrix(n: int, rounds: int, rng: np.random.Generator) -> np.ndarray:
    """Every sign vector of length ``n`` (``2**n`` rows) when that is at most ``rounds``, else ``rounds`` random."""
    if 2**n <= rounds:
        return (((np.arange(2**n)[:, None] >> np.arange(n)) & 1) * 2 - 1).astype(np.float64)
    return rng.choice([-1.0, 1.0], size=(rounds, n))


def seed_permutation_p(differences: np.ndarray, rounds: int = 20_000, seed: int = 0) -> float:
    """Two-sided p of H0 "the conditions are exchangeable within each training seed": the per-seed differences of
    success rate (``(S,)``, condition minus baseline, paired by seed) have their signs flipped at random; exact
    (all ``2**S`` flips) when that is at most ``rounds``."""
    d = np.asarray(differences, dtype=np.float64)
    if d.size == 0 or not np.any(d):
        return 1.0
    signs = _sign_matrix(d.size, rounds, np.random.default_rng(seed))
    sums = np.abs(signs @ d)
    observed = abs(d.sum())
    exact = 2**d.size <= rounds
    hits = np.sum(sums >= observed - 1e-12)
    return float(hits / len(signs)) if exact else float((hits + 1) / (len(signs) + 1))


def seed_state_bootstrap(a: np.ndarray, b: np.ndarray, rounds: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """95% percentile interval of ``mean(a) - mean(b)`` for ``(S, T)`` 0/1 outcomes paired by training seed (rows)
    and initial state (columns): seeds and states resampled with replacement, the same draw for both conditions
    (two-way bootstrap: the uncertainty of seeds and of the finite set of shared states)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    rng = np.random.default_rng(seed)
    s, t = a.shape
    diff = a - b
    seeds = rng.integers(0, s, (rounds, s))
    states = rng.integers(0, t, (rounds, t))
    # mean over the resampled grid = weights(seeds) @ diff @ weights(states) / (s t)
    seed_weights = np.zeros((rounds, s))
    np.add.at(seed_weights, (np.arange(rounds)[:, None], seeds), 1.0)
    state_weights = np.zeros((rounds, t))
    np.add.at(state_weights, (np.arange(rounds)[:, None], states), 1.0)
    means = np.einsum("rs,st,rt->r", seed_weights, diff, state_weights) / (s * t)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


@dataclass(frozen=True)
class Spread:
    """Sources of variation of the success outcomes, on the logit scale.

    Attributes:
        base_rate: mean success rate of the baseline condition.
        state_sd: standard deviation of the initial states' difficulty (shared by every cell).
        seed_sd: standard deviation of a cell's training-seed effect (independent per condition and seed).
    """

    base_rate: float
    state_sd: float
    seed_sd: float


_Z, _W = np.polynomial.hermite_e.hermegauss(40)
_W = _W / _W.sum()  # Gauss-Hermite nodes and weights of the standard normal


def _logistic(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _model_moments(intercept: float, state_sd: float, seed_sd: float) -> tuple[float, float, float]:
    """Under the logistic model: the mean rate, the variance over states of a state's rate (averaged over seeds)
    and the variance over seeds of a seed's rate (averaged over states)."""
    p = _logistic(intercept + state_sd * _Z[:, None] + seed_sd * _Z[None, :])  # (state node, seed node)
    mean = float(_W @ p @ _W)
    return mean, float(_W @ (p @ _W - mean) ** 2), float(_W @ (_W @ p - mean) ** 2)


def _solve_increasing(function: Any, target: float, low: float, high: float) -> float:
    """``x`` in ``[low, high]`` with ``function(x) == target`` for an increasing ``function`` (bisection; the
    nearest end when the target is outside the range)."""
    for _ in range(50):
        mid = (low + high) / 2
        low, high = (mid, high) if function(mid) < target else (low, mid)
    return (low + high) / 2


def estimate_spread(outcomes: np.ndarray) -> Spread:
    """Method-of-moments :class:`Spread` from ``(S, T)`` 0/1 outcomes of one condition (seeds x shared states): the
    logistic model's intercept and spreads whose mean rate, variance of the per-state rates and variance of the
    per-seed rates match the observed ones net of their Bernoulli share (a state's rate over S seeds has Bernoulli
    variance ``m (1 - m) / S``, estimated without bias by ``q (1 - q) / (S - 1)``; a seed's over T states about
    the same per-cell share over T). Zero spreads when the observed variance is within the Bernoulli share."""
    x = np.asarray(outcomes, dtype=np.float64)
    s, t = x.shape
    rate = float(np.clip(x.mean(), 0.02, 0.98))
    state_rates, seed_rates = x.mean(axis=0), x.mean(axis=1)
    cell_var = float(np.mean(state_rates * (1 - state_rates))) * s / max(1, s - 1)
    state_excess = max(0.0, float(np.var(state_rates, ddof=1)) - cell_var / s) if t > 1 and s > 1 else 0.0
    seed_excess = max(0.0, float(np.var(seed_rates, ddof=1)) - cell_var / t) if s > 1 else 0.0
    intercept, state_sd, seed_sd = _logit(rate), 0.0, 0.0
    for _ in range(20):
        intercept = _solve_increasing(lambda a, u=state_sd, v=seed_sd: _model_moments(a, u, v)[0], rate, -15.0, 15.0)
        state_sd = _solve_increasing(
            lambda u, a=intercept, v=seed_sd: _model_moments(a, u, v)[1], state_excess, 0.0, 8.0
        )
        seed_sd = _solve_increasing(
            lambda v, a=intercept, u=state_sd: _model_moments(a, u, v)[2], seed_excess, 0.0, 8.0
        )
    return Spread(rate, state_sd if state_excess > 0 else 0.0, seed_sd if seed_excess > 0 else 0.0)


def _logit(p: float) -> float:
    return math.log(p / (1 - p))


def _mean_rate(intercept: float, state_effects: np.ndarray) -> float:
    return float(np.mean(1.0 / (1.0 + np.exp(-(intercept + state_effects)))))


def _intercept_for(rate: float, state_effects: np.ndarray) -> float:
    """Logit intercept whose mean rate over ``state_effects`` is ``rate`` (bisection)."""
    low, high = -20.0, 20.0
    for _ in range(60):
        mid = (low + high) / 2
        low, high = (mid, high) if _mean_rate(mid, state_effects) < rate else (low, mid)
    return (low + high) / 2


def effect_intercepts(spread: Spread, effect: float, population: int = 20_000, seed: int = 0) -> tuple[float, float]:
    """Logit intercepts ``(baseline, treated)`` whose mean rates over the population of states (difficulty
    ``N(0, state_sd)``) are ``spread.base_rate`` and ``spread.base_rate + effect`` (points / 100, capped at 0.99)."""
    states = np.random.default_rng(seed).normal(0.0, spread.state_sd, population)
    return _intercept_for(spread.base_rate, states), _intercept_for(min(0.99, spread.base_rate + effect), states)


def simulate_outcomes(
    spread: Spread, intercepts: tuple[float, float], seeds: int, states: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One simulated experiment: ``(S, T)`` 0/1 outcomes of a treated and a baseline condition (logit intercepts
    ``intercepts = (baseline, treated)``, :func:`effect_intercepts`) sharing ``states`` initial states drawn once
    (difficulty ``N(0, state_sd)``), each (condition, seed) cell with its own seed effect ``N(0, seed_sd)``."""
    state_effects = rng.normal(0.0, spread.state_sd, states)

    def draw(intercept: float) -> np.ndarray:
        seed_effects = rng.normal(0.0, spread.seed_sd, (seeds, 1))
        logits = intercept + seed_effects + state_effects[None, :]
        return (rng.random((seeds, states)) < 1.0 / (1.0 + np.exp(-logits))).astype(np.float64)

    baseline, treated = intercepts
    return draw(treated), draw(baseline)


@dataclass(frozen=True)
class Verdict:
    """The pre-registered reading of a comparison.

    Attributes:
        difference: mean success difference (treated - baseline), points / 100.
        p: seed-level permutation p.
        interval: two-way bootstrap 95% interval of the difference.
        outcome: ``"cues help"`` (p < 0.05 and interval above 0), ``"no effect of 10 points or more"`` (interval's
            upper end below +0.10) or ``"inconclusive"``.
    """

    difference: float
    p: float
    interval: tuple[float, float]
    outcome: str


def verdict(
    treated: np.ndarray, baseline: np.ndarray, bootstrap_rounds: int = 10_000, permutation_rounds: int = 20_000
) -> Verdict:
    """The :class:`Verdict` of ``(S, T)`` 0/1 outcomes paired by seed (rows) and state (columns)."""
    t, b = np.asarray(treated, dtype=np.float64), np.asarray(baseline, dtype=np.float64)
    p = seed_permutation_p(t.mean(axis=1) - b.mean(axis=1), permutation_rounds)
    interval = seed_state_bootstrap(t, b, bootstrap_rounds)
    if p < 0.05 and interval[0] > 0:
        outcome = "cues help"
    elif interval[1] < 0.10:
        outcome = "no effect of 10 points or more"
    else:
        outcome = "inconclusive"
    return Verdict(float(t.mean() - b.mean()), p, interval, outcome)


def power_curve(
    spread: Spread,
    effects: list[float],
    seeds: int,
    states: int,
    simulations: int,
    bootstrap_rounds: int = 500,
    seed: int = 0,
) -> list[dict[str, float]]:
    """Per effect (points / 100): the fraction of ``simulations`` simulated experiments (:func:`simulate_outcomes`)
    whose :func:`verdict` is "cues help" (the power) and the fraction reading "no effect of 10 points or more"."""
    rng = np.random.default_rng(seed)
    rows = []
    for effect in effects:
        helps = no_large = 0
        intercepts = effect_intercepts(spread, effect)
        for _ in range(simulations):
            treated, baseline = simulate_outcomes(spread, intercepts, seeds, states, rng)
            v = verdict(treated, baseline, bootstrap_rounds, permutation_rounds=4096)
            helps += v.outcome == "cues help"
            no_large += v.outcome == "no effect of 10 points or more"
        rows.append({"effect": effect, "p_cues_help": helps / simulations, "p_no_large_effect": no_large / simulations})
    return rows


def effect_at_power(rows: list[dict[str, float]], power: float = 0.8) -> float | None:
    """Smallest effect of a :func:`power_curve` whose power reaches ``power`` (linear interpolation between grid
    points), None when no grid point does."""
    previous = None
    for row in rows:
        if row["p_cues_help"] >= power:
            if previous is None:
                return row["effect"]
            e0, p0 = previous["effect"], previous["p_cues_help"]
            return e0 + (power - p0) * (row["effect"] - e0) / (row["p_cues_help"] - p0)
        previous = row
    return None


def episode_bootstrap(
    errors: np.ndarray, episodes: np.ndarray, rounds: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """Root-mean-square of per-frame ``(N,)`` squared ``errors`` and its 95% percentile interval resampling the
    ``(N,)`` ``episodes`` (whole episodes, with replacement): ``(rmse, low, high)``."""
    errors, episodes = np.asarray(errors, dtype=np.float64), np.asarray(episodes)
    ids, inverse = np.unique(episodes, return_inverse=True)
    sums = np.bincount(inverse, weights=errors, minlength=len(ids))
    counts = np.bincount(inverse, minlength=len(ids)).astype(np.float64)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(ids), (rounds, len(ids)))
    rmse = np.sqrt(sums[draws].sum(axis=1) / counts[draws].sum(axis=1))
    low, high = np.percentile(rmse, [2.5, 97.5])
    return float(math.sqrt(sums.sum() / counts.sum())), float(low), float(high)


def paired_episode_bootstrap(
    errors_a: np.ndarray, errors_b: np.ndarray, episodes: np.ndarray, rounds: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """RMSE(a) - RMSE(b) of per-frame squared errors of two conditions on the same ``(N,)`` frames, with its 95%
    interval resampling whole episodes (the same draw for both): ``(difference, low, high)``."""
    ids, inverse = np.unique(np.asarray(episodes), return_inverse=True)
    counts = np.bincount(inverse, minlength=len(ids)).astype(np.float64)
    sums_a = np.bincount(inverse, weights=np.asarray(errors_a, np.float64), minlength=len(ids))
    sums_b = np.bincount(inverse, weights=np.asarray(errors_b, np.float64), minlength=len(ids))
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(ids), (rounds, len(ids)))
    n = counts[draws].sum(axis=1)
    diff = np.sqrt(sums_a[draws].sum(axis=1) / n) - np.sqrt(sums_b[draws].sum(axis=1) / n)
    low, high = np.percentile(diff, [2.5, 97.5])
    return (
        float(math.sqrt(sums_a.sum() / counts.sum()) - math.sqrt(sums_b.sum() / counts.sum())),
        float(low),
        float(high),
    )
