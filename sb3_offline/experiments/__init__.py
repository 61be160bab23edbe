"""The seed study's protocols and metrics, for any SB3 off-policy algorithm and ours."""

from sb3_offline.experiments.study import study_hyperparams
from sb3_offline.experiments.uniform import UNIFORM_ACTION, UNIFORM_OBSERVATION, UniformTransitions, feed_uniform_transitions

__all__ = ["UNIFORM_ACTION", "UNIFORM_OBSERVATION", "UniformTransitions", "feed_uniform_transitions", "study_hyperparams"]
