from sb3_offline.calql.calql import CQL, CalQL
from sb3_offline.calql.policies import CQLPolicy, MlpPolicy
from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_actor_rate, draw_common


def sample_cql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """CQL: the penalty weight alpha and the number of sampled actions."""
    params = {"cql_alpha": trial.suggest_float("cql_alpha", 0.5, 20.0, log=True),
              "n_actions": trial.suggest_categorical("n_actions", [4, 10])}  # fmt: skip
    return convert_common(draw_common(trial, draw_actor_rate(trial, params)))


def sample_calql_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """Cal-QL: CQL's values, plus the fraction of offline rows in online batches."""
    params = {"cql_alpha": trial.suggest_float("cql_alpha", 0.5, 20.0, log=True),
              "n_actions": trial.suggest_categorical("n_actions", [4, 10]),
              "mixing_ratio": trial.suggest_float("mixing_ratio", 0.25, 0.75)}  # fmt: skip
    return convert_common(draw_common(trial, draw_actor_rate(trial, params)))


ALGORITHMS = (
    Algorithm("cql", CQL, sample_cql_params, seed_batch=True, tiny={"n_actions": 2},
              variants=({"lagrange": True, "target_action_gap": 5.0},)),
    Algorithm("calql", CalQL, sample_calql_params, study={"cql_alpha": 5.0, "n_actions": 4}, seed_batch=True,
              tiny={"n_actions": 2}),
)

__all__ = ["ALGORITHMS", "CQL", "CQLPolicy", "CalQL", "MlpPolicy"]
