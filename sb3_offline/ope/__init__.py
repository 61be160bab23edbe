"""Choosing a policy without the environment: offline estimators (:mod:`.estimators`), as an SB3 callback
(:class:`OfflineEvaluationCallback`), Fitted Q Evaluation (:class:`FQE`), and the selection metrics
(:mod:`.selection`)."""

from sb3_offline.ope.callbacks import OfflineEvaluationCallback
from sb3_offline.ope.estimators import ESTIMATORS, estimate, model_functions
from sb3_offline.ope.fqe import FQE, fqe_returns

__all__ = ["ESTIMATORS", "FQE", "OfflineEvaluationCallback", "estimate", "fqe_returns", "model_functions"]
