"""How well an estimator picks a policy: rank correlation, regret@k and absolute error against the true returns
(DOPE's metrics, Fu et al. 2021), and the online-budget curve of Unifloral's UCB bandit (Jackson et al. 2025)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def spearman(estimates: Sequence[float], truth: Sequence[float]) -> float:
    """Spearman's rank correlation of ``estimates`` with ``truth`` (ties take their average rank; SciPy's
    ``spearmanr``). NaN when either side is constant."""
    from scipy.stats import spearmanr  # SciPy comes with the [experiments] extra (rliable's), not with the package

    estimates, truth = np.asarray(estimates, float), np.asarray(truth, float)
    if len(estimates) != len(truth) or len(truth) < 2:
        raise ValueError(f"spearman needs two sequences of the same length >= 2, got {len(estimates)} and {len(truth)}")
    if np.ptp(estimates) == 0 or np.ptp(truth) == 0:
        return float("nan")
    return float(spearmanr(estimates, truth).statistic)


def regret_at_k(estimates: Sequence[float], truth: Sequence[float], k: int = 1) -> float:
    """``max(truth) - max(truth of the k candidates the estimates rank highest)``: what trusting the estimator's top
    ``k`` costs (0 when the best candidate is among them). Ties in the estimates are broken towards the worse true
    value, so a constant estimator is not lucky."""
    estimates, truth = np.asarray(estimates, float), np.asarray(truth, float)
    if k < 1:
        raise ValueError(f"k must be >= 1, not {k}")
    order = np.lexsort((truth, -estimates))  # by estimate, highest first; among equal estimates, the worst truth first
    return float(truth.max() - truth[order[:k]].max())


def absolute_error(estimates: Sequence[float], truth: Sequence[float]) -> float:
    """Mean ``|estimate - truth|`` (for estimates in the truth's units)."""
    return float(np.mean(np.abs(np.asarray(estimates, float) - np.asarray(truth, float))))


def bandit_curve(
    rollouts: np.ndarray,
    max_pulls: int = 200,
    n_subsample: int = 20,
    ucb_alpha: float = 2.0,
    n_trials: int = 1000,
    seed: int = 0,
) -> np.ndarray:
    """Unifloral's online policy selection: the expected true score of the policy a UCB bandit recommends after
    ``k = 1 .. max_pulls`` online episodes.

    ``rollouts[i]`` are candidate ``i``'s stored evaluation episodes (returns). Each trial draws ``n_subsample``
    candidates without replacement (all of them when there are fewer); a pull of arm ``i`` replays one of its
    rollouts drawn uniformly; the arm pulled maximises ``mean_i + sqrt(ucb_alpha ln t / (n_i + 1e-9))`` (``t`` from
    1, ties at random, so every arm is pulled once first); after each pull the recommendation is the arm of the
    highest empirical mean (ties at random), scored by that candidate's true mean (the mean of all its rollouts).
    Returns ``[n_trials, max_pulls]``: each trial's score after each pull.
    """
    rollouts = np.asarray(rollouts, dtype=np.float64)
    if rollouts.ndim != 2 or rollouts.shape[1] == 0:
        raise ValueError(f"rollouts must be [candidates, episodes] with episodes >= 1, got shape {rollouts.shape}")
    rng = np.random.default_rng(seed)
    n_policies, n_rollouts = rollouts.shape
    m = min(n_subsample, n_policies)
    true_means = rollouts.mean(axis=1)
    arms = np.argsort(rng.random((n_trials, n_policies)), axis=1)[:, :m]  # [trials, m] candidates of each trial
    sums, counts = np.zeros((n_trials, m)), np.zeros((n_trials, m))
    rows = np.arange(n_trials)
    scores = np.empty((n_trials, max_pulls))
    for t in range(1, max_pulls + 1):
        means = np.divide(sums, counts, out=np.zeros_like(sums), where=counts > 0)
        ucb = means + np.sqrt(ucb_alpha * np.log(t) / (counts + 1e-9))
        ucb[counts == 0] = np.inf  # never pulled: pulled first, whatever the scale of the returns
        pulled = _argmax_random_ties(ucb, rng)
        episode = rng.integers(n_rollouts, size=n_trials)
        sums[rows, pulled] += rollouts[arms[rows, pulled], episode]
        counts[rows, pulled] += 1
        means = np.where(counts > 0, sums / np.maximum(counts, 1), -np.inf)
        best = _argmax_random_ties(means, rng)
        scores[:, t - 1] = true_means[arms[rows, best]]
    return scores


def _argmax_random_ties(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Row-wise argmax, a tie broken uniformly at random."""
    top = values == values.max(axis=1, keepdims=True)
    return np.argmax(top * rng.random(values.shape), axis=1)


def bandit_summary(scores: np.ndarray, n_bootstrap: int = 1000, seed: int = 0) -> dict[str, np.ndarray]:
    """The mean over trials of :func:`bandit_curve`'s scores at each pull count, with a percentile-bootstrap 95 %
    interval over the trials (Unifloral's; SciPy's ``bootstrap``, the trials resampled together for every pull
    count). One trial has no spread: its interval is its score."""
    scores = np.asarray(scores, dtype=np.float64)
    mean = scores.mean(axis=0)
    low, high = mean, mean
    if len(scores) > 1:
        from scipy.stats import bootstrap  # SciPy comes with the [experiments] extra (rliable's), not with the package

        # resamples in batches of about 128 MB: all of them at once would hold n_bootstrap copies of the scores
        batch = max(1, 2**24 // scores.size)
        result = bootstrap((scores,), np.mean, n_resamples=n_bootstrap, confidence_level=0.95, method="percentile",
                           axis=0, vectorized=True, batch=batch, rng=np.random.default_rng(seed))  # fmt: skip
        low, high = result.confidence_interval
    return {"pulls": np.arange(1, scores.shape[1] + 1), "mean": mean, "low": low, "high": high}
