"""The select protocol: candidates with their true returns and offline estimates, scored against the truth."""

import json
import os

import numpy as np
import pytest
from scipy.stats import spearmanr

from sb3_offline.cli import main
from sb3_offline.experiments.select import load_candidates, selection_results


def _select(folder, *extra: str) -> int:
    return main([
        "experiment", "select", "--datasets", "tests/pendulum/random-v0", "--algos", "iql",
        "--grid", "iql.expectile:0.7,0.9", "--seeds", "2", "--steps", "20", "--checkpoints", "2",
        "--eval-episodes", "2", "-params", "batch_size:64", "--jobs", "0", "--quiet", "-f", str(folder), *extra,
    ])  # fmt: skip


@pytest.fixture(scope="module")
def selection(pendulum_small, tmp_path_factory):
    folder = tmp_path_factory.mktemp("select") / "run"
    assert _select(folder, "--fqe-steps", "10") == 0
    return folder


def test_every_candidate_has_its_truth_and_its_estimates(selection):
    cells = sorted(os.listdir(selection / "cells"))
    assert cells == [f"iql[expectile={e}]__tests-pendulum-random-v0__seed{s}" for e in (0.7, 0.9) for s in (0, 1)]
    held_out = set()
    for cell in cells:
        result = json.loads((selection / "cells" / cell / "result.json").read_text())
        held_out.add(tuple(result["cell"]["hyperparams"]["validation_episodes"]))
        evaluations = np.load(selection / "cells" / cell / "evaluations.npz")
        assert [c["timestep"] for c in result["candidates"]] == evaluations["timesteps"].tolist() == [10, 20]
        for candidate, returns in zip(result["candidates"], evaluations["results"]):
            assert candidate["returns"] == pytest.approx(returns.tolist())
            # Pendulum pays <= 0: a discounted return (gamma 0.99, 200 steps) lies between gamma^200 x and 1 x it.
            for undiscounted, discounted in zip(candidate["returns"], candidate["discounted_returns"]):
                assert undiscounted < discounted < 0.99**200 * undiscounted or undiscounted == discounted == 0
            assert set(candidate["estimates"]) == {"td_error", "average_value", "initial_state_value",
                                                   "discounted_advantage", "soft_opc", "action_difference",
                                                   "dataset_q", "fqe"}  # fmt: skip
    assert len(held_out) == 1  # every candidate is scored on the same validation episodes


def test_the_estimators_are_scored_per_seed_against_the_truth(selection):
    results = json.loads((selection / "selection.json").read_text())["tests/pendulum/random-v0"]
    assert results["seeds"] == [0, 1] and results["candidates_per_seed"] == 4 and results["unit"] == "normalized score"
    candidates = load_candidates(str(selection))
    for k, seed in enumerate((0, 1)):
        pool = [c for c in candidates if c["seed"] == seed]
        truth = [np.mean(c["returns"]) for c in pool]
        values = [c["estimates"]["initial_state_value"] for c in pool]
        expected = spearmanr(values, truth).statistic
        assert results["estimators"]["initial_state_value"]["spearman"]["per_seed"][k] == pytest.approx(expected)
        error = np.mean(np.abs(np.array(values) - [np.mean(c["discounted_returns"]) for c in pool]))
        assert results["estimators"]["initial_state_value"]["absolute_error"]["per_seed"][k] == pytest.approx(error)
        # A lower TD error ranks higher: its correlation is that of the negated estimate.
        td = [-c["estimates"]["td_error"] for c in pool]
        assert results["estimators"]["td_error"]["spearman"]["per_seed"][k] == pytest.approx(spearmanr(td, truth).statistic)
    # One algorithm here: its own pool is the whole pool.
    by = results["by_algorithm"]["iql"]["fqe"]
    assert by["spearman"][0] == pytest.approx(results["estimators"]["fqe"]["spearman"]["mean"][0])
    assert by["regret@1"][0] == pytest.approx(results["estimators"]["fqe"]["regret@1"]["mean"][0])
    mean, low, high = results["estimators"]["fqe"]["regret@1"]["mean"]
    assert low <= mean <= high and mean >= 0
    assert len(results["bandit"]["mean"]) == 200 and results["best"][0] >= results["average"][0]
    again = selection_results(str(selection), bandit_pulls=5, bandit_trials=20)["tests/pendulum/random-v0"]
    assert again["estimators"]["fqe"]["spearman"]["per_seed"] == results["estimators"]["fqe"]["spearman"]["per_seed"]
    for name in ("select", "budget"):
        assert (selection / "plots" / f"{name}-tests-pendulum-random-v0.png").is_file()
        assert (selection / "plots" / f"{name}-tests-pendulum-random-v0.csv").is_file()


def test_fqe_and_the_estimators_leave_the_candidates_training_as_it_was(selection, tmp_path):
    assert _select(tmp_path / "plain", "--seeds", "1") == 0  # no FQE, seed 0 only
    with_fqe = [c for c in load_candidates(str(selection)) if c["seed"] == 0]
    plain = load_candidates(str(tmp_path / "plain"))
    assert len(plain) == 4
    assert [c["returns"] for c in with_fqe] == [c["returns"] for c in plain]
    assert [c["estimates"]["dataset_q"] for c in with_fqe] == [c["estimates"]["dataset_q"] for c in plain]


def test_the_results_page_carries_the_selection(selection, tmp_path):
    page = tmp_path / "docs" / "results.md"
    assert main(["report", str(selection), "-o", str(page)]) == 0
    text = page.read_text()
    assert "## select: tests/pendulum/random-v0" in text and "experiment select --datasets" in text
    results = json.loads((selection / "selection.json").read_text())["tests/pendulum/random-v0"]
    rho = results["estimators"]["fqe"]["spearman"]["mean"]
    assert f"| fqe | {rho[0]:.2f} [{rho[1]:.2f}, {rho[2]:.2f}] |" in text
    assert "UCB bandit" in text and "8 candidates per seed" not in text and "4 candidates per seed" in text
    for name in ("select", "budget"):
        assert (tmp_path / "docs" / "figures" / "results" / f"run-{name}-tests-pendulum-random-v0.png").is_file()


def test_the_select_protocol_refuses_what_it_cannot_do(pendulum_small, tmp_path, capsys):
    assert main(["experiment", "select", "--datasets", "tests/pendulum/random-v0", "--algos", "sac", "--steps", "10",
                 "-f", str(tmp_path / "x")]) == 2  # fmt: skip
    assert "trains offline" in capsys.readouterr().err
    assert _select(tmp_path / "y", "--validation-fraction", "0") == 2
    assert "held-out episodes" in capsys.readouterr().err
    assert _select(tmp_path / "z", "--steps", "21") == 2  # 2 checkpoints do not divide 21 steps
    assert "multiple of --checkpoints" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["experiment", "select", "--datasets", "d", "--algos", "iql", "--steps", "10", "--grid", "expectile:0.7"])


def test_the_budget_plot_s_legend_is_beside_its_lines(selection, monkeypatch):
    from sb3_offline.experiments import select

    figures = {}

    def keep(fig, plt, out_dir, name, metadata=None):
        fig.canvas.draw()
        figures[name] = fig
        return [os.path.join(out_dir, f"{name}.png")]

    monkeypatch.setattr(select, "save", keep)
    select.plot_selection(str(selection), selection_results(str(selection)))
    fig = figures["budget-tests-pendulum-random-v0"]
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    assert not legend.overlaps(ax.get_window_extent())  # it covers none of the lines
    import matplotlib.pyplot as plt

    plt.close("all")
