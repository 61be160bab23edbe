"""The options of one training run, named as ``sb3-offline train``'s flags (and RL Zoo's) name them: what
:func:`~sb3_offline.run.train.train` takes, and what the run folder's ``args.yml`` keeps (:mod:`sb3_offline.run.folder`)."""

from __future__ import annotations

import dataclasses
from typing import Any


@dataclasses.dataclass
class TrainOptions:
    """The options of a training run, named as ``sb3-offline train``'s flags (and RL Zoo's) name them."""

    algo: str
    dataset: str | None = None
    env: str | None = None
    conf_file: str | None = None
    seed: int = 0
    offline_steps: int | None = None
    online_steps: int | None = None
    n_timesteps: int | None = None
    eval_freq: int = 5000
    eval_episodes: int = 10
    log_folder: str = "logs"
    device: str = "auto"
    threads: int = 0
    verbose: int = 0
    progress: bool = True
    # seconds between two status lines where there is no progress bar (None: SB3_OFFLINE_STATUS_INTERVAL, else 30)
    status_interval: float | None = None
    hyperparams: dict[str, Any] | None = None
    tensorboard_log: str = ""
    trained_agent: str = ""
    save_freq: int = -1
    env_kwargs: dict[str, Any] | None = None
    gym_packages: list[str] = dataclasses.field(default_factory=list)
    eval_env_kwargs: dict[str, Any] | None = None
    n_eval_envs: int = 1
    save_replay_buffer: bool = False
    uuid: bool = False
    # set once the training starts: from there an error is the run's, not its input's
    training_started: bool = dataclasses.field(default=False, compare=False)

    @classmethod
    def from_namespace(cls, namespace: Any) -> TrainOptions:
        names = {f.name for f in dataclasses.fields(cls)} - {"training_started"}
        return cls(**{k: v for k, v in vars(namespace).items() if k in names})

    def arguments(self) -> dict[str, Any]:
        """The options as RL Zoo's ``args.yml`` keeps them."""
        return {k: v for k, v in sorted(dataclasses.asdict(self).items()) if k != "training_started"}
