"""The study's statistics across runs: IQM with stratified-bootstrap confidence intervals (rliable), Q1-Q3, the
study's regret and a regret against a fixed reference, and the last evaluations for histograms.

Needs the ``[experiments]`` extra (rliable). Scores are arrays of shape ``(runs, points)``: one row per seed, one
column per evaluation point (or per task, for a table), each value the mean return of that evaluation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# From this many runs on, a table shows the IQM and its bootstrap interval; below it, the mean of the runs and their
# range (with 3 runs the 25 % trimmed mean trims nothing, and a percentile bootstrap's interval is the runs' range).
MIN_RUNS_FOR_IQM = 4


def statistic_name(runs: int) -> str:
    """``"IQM"`` from :data:`MIN_RUNS_FOR_IQM` runs on, else ``"mean"``."""
    return "IQM" if runs >= MIN_RUNS_FOR_IQM else "mean"


def _rliable():
    try:  # rliable is the [experiments] extra
        from rliable import library, metrics
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError("IQM and its intervals come from rliable: pip install 'sb3-offline[experiments]'") from e
    return library, metrics


def iqm(scores) -> float:
    """Interquartile mean of all the scores (rliable's ``aggregate_iqm``: the mean of the middle 50 %)."""
    _, metrics = _rliable()
    return float(metrics.aggregate_iqm(np.asarray(scores, dtype=np.float64)))


def iqm_interval(scores, confidence: float = 0.95, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """(IQM, low, high): the IQM of ``(runs, tasks)`` scores and its stratified-bootstrap confidence interval
    (rliable's ``get_interval_estimates``, runs resampled within each task)."""
    library, _ = _rliable()
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[:, None]
    np.random.seed(seed)  # rliable's bootstrap draws from NumPy's global generator
    point, interval = library.get_interval_estimates(
        {"x": scores}, lambda x: _column_iqms(x.reshape(-1, 1)), reps=reps, confidence_interval_size=confidence
    )
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def mean_intervals(scores, confidence: float = 0.95, reps: int = 2000, seed: int = 0) -> list[tuple[float, float, float]]:
    """(mean, low, high) of each column of ``(runs, k)`` scores: the mean over the runs and rliable's stratified
    bootstrap interval (runs resampled within each column), for all ``k`` columns in one bootstrap."""
    library, _ = _rliable()
    scores = np.asarray(scores, dtype=np.float64)
    np.random.seed(seed)
    point, interval = library.get_interval_estimates(
        {"x": scores}, lambda x: np.mean(x, axis=0), reps=reps, confidence_interval_size=confidence
    )
    return [(float(p), float(lo), float(hi)) for p, lo, hi in zip(point["x"], interval["x"][0], interval["x"][1])]


def _column_iqms(x: np.ndarray) -> np.ndarray:
    """rliable's ``aggregate_iqm`` of each slice ``x[..., t]`` at once: SciPy's 25 % trimmed mean of its values (the
    mean of the sorted values from ``int(n / 4)`` to ``n - int(n / 4)``, as ``scipy.stats.trim_mean`` cuts them), in
    NumPy. The bootstrap calls it once per replicate; SciPy's own call costs about a millisecond there, which made a
    page of intervals minutes long (``tests/test_metrics.py`` checks it against ``aggregate_iqm``)."""
    x = np.sort(x.reshape(-1, x.shape[-1]), axis=0)
    cut = int(0.25 * x.shape[0])
    return x[cut : x.shape[0] - cut].mean(axis=0)


def curve_statistics(scores, confidence: float = 0.95, reps: int = 2000, seed: int = 0) -> dict[str, np.ndarray]:
    """Per evaluation point of ``(runs, points)`` scores: the IQM across runs with its interval, and Q1 / Q3.

    One stratified bootstrap serves the whole curve, as rliable's sample-efficiency curves do (scores of shape
    ``(runs, tasks, points)``; the runs are resampled at each point on its own), with the IQMs of all the points in one
    call per replicate: a page of curves in seconds rather than minutes."""
    library, _ = _rliable()
    scores = np.asarray(scores, dtype=np.float64)
    np.random.seed(seed)
    point, interval = library.get_interval_estimates(
        {"x": scores[:, None, :]}, _column_iqms, reps=reps, confidence_interval_size=confidence
    )
    return {
        "iqm": point["x"],
        "iqm_low": interval["x"][0],
        "iqm_high": interval["x"][1],
        "q1": np.percentile(scores, 25, axis=0),
        "q3": np.percentile(scores, 75, axis=0),
    }


def center_interval(values, confidence: float = 0.95, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """(point, low, high) of one value per run: the IQM and its 95 % bootstrap interval from :data:`MIN_RUNS_FOR_IQM`
    runs on (:func:`iqm_interval`), else the mean of the runs and their lowest and highest value."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) >= MIN_RUNS_FOR_IQM:
        return iqm_interval(values[:, None], confidence, reps, seed)
    return float(values.mean()), float(values.min()), float(values.max())


def study_regret(iqm_curve, q3_curve) -> float:
    """The seed study's regret: the sum over the (online) evaluation points of ``max(Q3) - IQM_t``, where
    ``max(Q3)`` is the algorithm's own best Q3 over those points."""
    iqm_curve, q3_curve = np.asarray(iqm_curve, dtype=np.float64), np.asarray(q3_curve, dtype=np.float64)
    return float(np.sum(q3_curve.max() - iqm_curve))


def _runs_bootstrap(scores, statistic, confidence: float, reps: int, seed: int) -> tuple[float, float, float]:
    """(value, low, high): ``statistic`` of ``(runs, points)`` scores and its bootstrap confidence interval (rliable's
    ``get_interval_estimates``: the runs resampled with their whole curves, and ``statistic`` computed again from
    each replicate's runs)."""
    library, _ = _rliable()
    scores = np.asarray(scores, dtype=np.float64)

    # The bootstrap resamples the runs' indices (one task), and each replicate takes those runs' whole curves: a
    # regret is a function of the curves (each point's IQM, and for the study's the best Q3 over the points).
    def of_rows(rows: np.ndarray) -> np.ndarray:
        return np.array([statistic(scores[rows.astype(int).ravel()])])

    np.random.seed(seed)
    point, interval = library.get_interval_estimates(
        {"x": np.arange(len(scores), dtype=np.float64)[:, None]}, of_rows, reps=reps, confidence_interval_size=confidence
    )
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def study_regret_interval(scores, confidence: float = 0.95, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """(regret, low, high): :func:`study_regret` of ``(runs, points)`` scores (the IQM and Q3 across runs at each
    point) and its bootstrap confidence interval over the runs (:func:`_runs_bootstrap`)."""
    return _runs_bootstrap(scores, lambda x: study_regret(_column_iqms(x), np.percentile(x, 75, axis=0)),
                           confidence, reps, seed)  # fmt: skip


def reference_regret_interval(scores, reference: float, confidence: float = 0.95, reps: int = 2000,
                              seed: int = 0) -> tuple[float, float, float]:  # fmt: skip
    """(regret, low, high): :func:`reference_regret` of ``(runs, points)`` scores against ``reference`` and its
    bootstrap confidence interval over the runs (:func:`_runs_bootstrap`)."""
    return _runs_bootstrap(scores, lambda x: reference_regret(_column_iqms(x), reference), confidence, reps, seed)


def reference_regret(iqm_curve, reference: float) -> float:
    """Regret against a fixed reference return (the same for every algorithm on an env): ``sum_t (ref - IQM_t)``."""
    return float(np.sum(reference - np.asarray(iqm_curve, dtype=np.float64)))


def last_evaluations(scores, fraction: float = 0.01) -> np.ndarray:
    """The evaluations of the last ``fraction`` of the points (at least one), of every run, flattened: the study's
    histograms of the last 1 %."""
    scores = np.asarray(scores, dtype=np.float64)
    k = max(1, int(round(fraction * scores.shape[1])))
    return scores[:, -k:].ravel()


def summary(scores, online_from: int = 0, reference: float | None = None, **kwargs: Any) -> dict[str, Any]:
    """Curve statistics, the final value with its interval, and the regrets over the points from ``online_from`` on.

    From :data:`MIN_RUNS_FOR_IQM` runs on: the IQM with rliable's bootstrap intervals (``statistic`` ``"IQM"``).
    Below that (``statistic`` ``"mean"``): the same keys hold the mean of the runs and their range: the curve's
    ``iqm`` / ``iqm_low`` / ``iqm_high`` are the mean, lowest and highest run at each point, and each regret is the mean
    of the runs' own regrets (each run's curve standing for its IQM and Q3) with their lowest and highest."""
    scores = np.asarray(scores, dtype=np.float64)
    runs = len(scores)
    out: dict[str, Any] = {"statistic": statistic_name(runs), "runs": runs}
    if runs >= MIN_RUNS_FOR_IQM:
        stats = curve_statistics(scores, **kwargs)
        out.update({k: v.tolist() for k, v in stats.items()})
        out["study_regret"] = study_regret(stats["iqm"][online_from:], stats["q3"][online_from:])
        _, out["study_regret_low"], out["study_regret_high"] = study_regret_interval(scores[:, online_from:], **kwargs)
    else:
        out.update(iqm=scores.mean(axis=0).tolist(), iqm_low=scores.min(axis=0).tolist(),
                   iqm_high=scores.max(axis=0).tolist(), q1=np.percentile(scores, 25, axis=0).tolist(),
                   q3=np.percentile(scores, 75, axis=0).tolist())  # fmt: skip
        own = [study_regret(run[online_from:], run[online_from:]) for run in scores]
        out["study_regret"], out["study_regret_low"], out["study_regret_high"] = center_interval(own)
    out["final_iqm"], out["final_iqm_low"], out["final_iqm_high"] = center_interval(scores[:, -1], **kwargs)
    if reference is not None:
        out["reference"] = float(reference)
        if runs >= MIN_RUNS_FOR_IQM:
            out["reference_regret"] = reference_regret(out["iqm"][online_from:], reference)
            _, out["reference_regret_low"], out["reference_regret_high"] = reference_regret_interval(
                scores[:, online_from:], reference, **kwargs)  # fmt: skip
        else:
            own = [reference_regret(run[online_from:], reference) for run in scores]
            out["reference_regret"], out["reference_regret_low"], out["reference_regret_high"] = center_interval(own)
    return out


# rliable's aggregate metrics, in the order of its figures (Agarwal et al. 2021, figure 9): each of ``(runs, tasks)``
# final scores; the optimality gap is the mean shortfall below a threshold ``gamma`` (the scores clipped there).
AGGREGATE_METRICS = ("Median", "IQM", "Mean", "Optimality gap")


def aggregate_intervals(scores, gamma: float, confidence: float = 0.95, reps: int = 2000,
                        seed: int = 0) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The :data:`AGGREGATE_METRICS` of ``(runs, tasks)`` scores (rliable's ``aggregate_median``, ``aggregate_iqm``,
    ``aggregate_mean``, ``aggregate_optimality_gap`` at ``gamma``) and their stratified-bootstrap intervals: the point
    estimates (4,) and the intervals (2, 4), rows low and high."""
    library, metrics = _rliable()
    scores = np.asarray(scores, dtype=np.float64)

    def aggregates(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_median(x), metrics.aggregate_iqm(x), metrics.aggregate_mean(x),
                         metrics.aggregate_optimality_gap(x, gamma)])  # fmt: skip

    np.random.seed(seed)  # one seed per algorithm: its interval does not depend on which others are beside it
    point, interval = library.get_interval_estimates({"x": scores}, aggregates, reps=reps, confidence_interval_size=confidence)
    return np.asarray(point["x"]), np.asarray(interval["x"])


def improvement_probability(scores_x, scores_y, confidence: float = 0.95, reps: int = 2000,
                            seed: int = 0) -> tuple[float, float, float]:  # fmt: skip
    """(P(X > Y), low, high): rliable's probability of improvement of ``(runs_x, tasks)`` scores over ``(runs_y,
    tasks)`` scores (the Mann-Whitney U statistic over the pairs of runs of each task, averaged over the tasks: the
    chance that a run of X beats a run of Y, a tie counting half) and its stratified independent bootstrap interval
    (the runs of X and of Y resampled apart)."""
    library, metrics = _rliable()
    pair = (np.asarray(scores_x, dtype=np.float64), np.asarray(scores_y, dtype=np.float64))
    np.random.seed(seed)  # one seed per pair
    point, interval = library.get_interval_estimates(
        {"x,y": pair}, metrics.probability_of_improvement, reps=reps, confidence_interval_size=confidence
    )
    low, high = np.asarray(interval["x,y"], dtype=np.float64).reshape(2)
    return float(point["x,y"]), float(low), float(high)


def performance_profile(scores, taus, confidence: float = 0.95, reps: int = 2000,
                        seed: int = 0) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """rliable's performance profile of ``(runs, tasks)`` scores (its score distribution: the fraction of runs, over
    every task, that score above each threshold of ``taus``) and its stratified-bootstrap interval: (len(taus),) and
    (2, len(taus))."""
    library, _ = _rliable()
    np.random.seed(seed)  # rliable's profiles draw from NumPy's global generator (they take no random state)
    profiles, intervals = library.create_performance_profile(
        {"x": np.asarray(scores, dtype=np.float64)}, np.asarray(taus, dtype=np.float64), reps=reps,
        confidence_interval_size=confidence, custom_profile_func=_score_distribution)  # fmt: skip
    return np.asarray(profiles["x"]), np.asarray(intervals["x"])


def _score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """rliable's ``score_distributions`` (the fraction of all the scores above each tau) at every tau at once: its own
    is ``np.vectorize``'d over the taus, a Python call per tau in each of the bootstrap's replicates (seconds per
    profile; ``tests/test_metrics.py`` checks the two agree)."""
    return np.mean(scores.reshape(-1, 1) > taus.reshape(1, -1), axis=0)
