from sb3_offline.common.declaration import Algorithm
from sb3_offline.common.samplers import convert_common, draw_common
from sb3_offline.rebrac.policies import MlpPolicy, ReBRACPolicy
from sb3_offline.rebrac.rebrac import ReBRAC


def sample_rebrac_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """ReBRAC: the actor's and the critic's penalty weights (CORL's grid: 0.0005 to 1)."""
    params = {"actor_bc_coef": trial.suggest_float("actor_bc_coef", 5e-4, 1.0, log=True),
              "critic_bc_coef": trial.suggest_float("critic_bc_coef", 5e-4, 1.0, log=True)}  # fmt: skip
    return convert_common(draw_common(trial, params))


ALGORITHMS = (Algorithm("rebrac", ReBRAC, sample_rebrac_params, online=False),)

__all__ = ["ALGORITHMS", "MlpPolicy", "ReBRAC", "ReBRACPolicy"]
