"""Saving and loading an offline algorithm: SB3's ``save`` / ``load`` made atomic, with the replay buffer's generators
(the sampler state) saved in the zip, and the checks that run before a zip is loaded (the file exists, the class that
saved it is the one loading it). :class:`Persistence` is one of
:class:`~sb3_offline.common.offline_algorithm.OfflineAlgorithm`'s bases."""

from __future__ import annotations

import base64
import os
from typing import Any

import cloudpickle
import gymnasium as gym
import torch as th

from sb3_offline.common.buffers import OfflineReplayBuffer
from sb3_offline.common.checks import check_not_vec_normalized
from sb3_offline.files import atomic_path, saved_model_data, sb3_path


def _saved_with(path: Any, key: str) -> bool:
    """Whether the model zip at ``path`` saved the attribute ``key`` (a file object is taken as a current save)."""
    data = saved_model_data(path)
    return data is None or key in data


def _algorithm_classes() -> list[type]:
    """Every OfflineAlgorithm subclass defined so far (this package's and a user's), parents before children."""
    found: list[type] = []
    todo = list(Persistence.__subclasses__())  # OfflineAlgorithm, then the algorithms
    while todo:
        cls = todo.pop(0)
        if cls not in found:
            found.append(cls)
            todo.extend(cls.__subclasses__())
    return found


def _own_policy(cls: type) -> type | None:
    """The policy class ``cls("MlpPolicy", ...)`` builds, or ``None`` when it has no alias (an abstract base)."""
    policy = getattr(cls, "policy_aliases", {}).get("MlpPolicy")
    return policy if isinstance(policy, type) else None


def _saved_policy_class(path: Any, custom_objects: dict[str, Any] | None) -> type | None:
    """The policy class a model zip was saved with (as SB3's ``load`` will read it), or ``None`` when it cannot be
    told without SB3's load (a file object, an unreadable zip, a class that no longer imports)."""
    if custom_objects and "policy_class" in custom_objects:
        policy = custom_objects["policy_class"]
        return policy if isinstance(policy, type) else None
    data = saved_model_data(path)
    entry = (data or {}).get("policy_class")
    if not isinstance(entry, dict) or ":serialized:" not in entry:
        return None
    try:
        policy = cloudpickle.loads(base64.b64decode(entry[":serialized:"]))
    except Exception:  # SB3's load reports it (or the custom_objects fix it)
        return None
    return policy if isinstance(policy, type) else None


def check_saved_by(cls: type, path: Any, custom_objects: dict[str, Any] | None = None) -> None:
    """Refuse, before anything is built, a model zip saved by an algorithm whose policy ``cls`` does not build.

    The zip records its policy class, not its algorithm: the algorithms that saved it are those whose own policy is
    the most specific base of that class (EDAC and SAC-N share one, CQL and Cal-QL another), and they load each
    other's zips. A class without a policy alias of its own is not checked.
    """
    own = _own_policy(cls)
    saved = _saved_policy_class(path, custom_objects)
    if own is None or saved is None:
        return
    bases = {c: p for c in _algorithm_classes() if (p := _own_policy(c)) is not None and issubclass(saved, p)}
    # The most specific of those bases: CQLPolicy (CQL, Cal-QL), not the EDACPolicy it derives from (EDAC, SAC-N).
    closest = [c for c, p in bases.items() if not any(q is not p and issubclass(q, p) for q in bases.values())]
    if cls in closest:
        return
    policy = f"policy {saved.__name__}"
    if not closest:
        raise ValueError(
            f"{path}: this zip was saved with {policy} ({saved.__module__}), which no sb3-offline algorithm builds: "
            f"load it with the class that saved it, not {cls.__name__}.load."
        )
    names = list(dict.fromkeys(c.__name__ for c in closest))
    raise ValueError(
        f"{path}: this zip was saved by {' or '.join(names)} ({policy}): load it with "
        f"{' or '.join(f'{n}.load' for n in names)}, not {cls.__name__}.load."
    )


def check_spaces_load(path: Any, custom_objects: dict[str, Any] | None = None) -> None:
    """Refuse, naming the cause, a zip whose observation or action space does not load here (saved by an older
    layout of a class, or with another gymnasium): SB3 would drop them with a warning and then fail with "The
    observation_space and action_space were not given"."""
    data = saved_model_data(path) or {}
    for key in ("observation_space", "action_space"):
        entry = data.get(key)
        if (custom_objects and key in custom_objects) or not isinstance(entry, dict) or ":serialized:" not in entry:
            continue
        try:
            cloudpickle.loads(base64.b64decode(entry[":serialized:"]))
        except Exception as e:  # noqa: BLE001 - whatever unpickling raises, the message says which and what to do
            raise ValueError(
                f"{path}: its {key} does not load here ({type(e).__name__}: {e}); it was saved by another version of "
                f"sb3-offline, SB3 or gymnasium. Load it with that version, or give the space: "
                f"load(..., custom_objects={{{key!r}: env.{key}}})"
            ) from None


def check_model_file(cls: type, path: Any) -> None:
    """A path to load must be a file, or one with SB3's ``.zip`` added: else FileNotFoundError naming the path
    given and the file looked for (SB3's own error names the path with ``.zip`` added once more)."""
    if not isinstance(path, (str, os.PathLike)) or os.path.exists(path):  # a folder: SB3's error says so
        return
    looked_for = sb3_path(path, "zip")
    if os.path.isfile(looked_for) or os.path.isfile(f"{os.fspath(path)}.zip"):
        return
    given = os.fspath(path)
    where = "no such file" if looked_for == given else f"no model zip at {looked_for}"
    raise FileNotFoundError(f"{cls.__name__}.load({given!r}): {where}")


class Persistence:
    """``save`` / ``load`` / ``save_replay_buffer`` of an offline algorithm (see the module's docstring)."""

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            *("_offline_data", "_validation_data", "_log_sums", "_log_keys", "_log_count", "sampler_state", "_step_fn"),
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], ["sampler_state"]

    def _sampler_state(self) -> th.Tensor:
        """The replay buffer's two generators as one uint8 tensor (a torch variable of the saved model). They are the
        source of all training randomness (batches, and the policy noise inside updates), so a loaded model draws
        the same batches and noise as one that never stopped."""
        assert isinstance(self.replay_buffer, OfflineReplayBuffer)
        states = [self.replay_buffer.generator.get_state(), self.replay_buffer.count_generator.get_state()]
        return th.cat([th.tensor([len(states[0])], dtype=th.int64).view(th.uint8), *states])

    def _restore_sampler_state(self, state: th.Tensor) -> None:
        assert isinstance(self.replay_buffer, OfflineReplayBuffer)
        state = state.cpu()
        n = int(state[:8].view(th.int64))
        self.replay_buffer.count_generator.set_state(state[8 + n :].clone())
        try:
            self.replay_buffer.generator.set_state(state[8 : 8 + n].clone())
        except RuntimeError:  # saved on another kind of device: continue from the count generator
            self.replay_buffer.generator.manual_seed(
                int(th.randint(2**62, (1,), generator=self.replay_buffer.count_generator))
            )

    def save(self, path, exclude=None, include=None) -> None:
        """SB3's ``save``, atomically: the zip is written beside ``path``, fsynced, then moved over it, so a save
        killed part way leaves the previous file whole. Refuses a model whose parameters are NaN or infinite."""
        self._check_finite_parameters("saving the model")
        self.sampler_state = self._sampler_state()
        if not isinstance(path, (str, os.PathLike)):  # a file object: SB3 writes to it as given
            super().save(path, exclude, include)
            return
        with atomic_path(sb3_path(path, "zip")) as tmp:
            super().save(tmp, exclude, include)

    def save_replay_buffer(self, path) -> None:
        """SB3's ``save_replay_buffer``, atomically (see :meth:`save`)."""
        if not isinstance(path, (str, os.PathLike)):
            super().save_replay_buffer(path)
            return
        with atomic_path(sb3_path(path, "pkl")) as tmp:
            super().save_replay_buffer(tmp)

    @classmethod
    def load(
        cls,
        path,
        env=None,
        device="auto",
        custom_objects=None,
        print_system_info=False,
        force_reset=True,
        dataset=None,
        **kwargs,
    ):
        """SB3's ``load``; ``dataset=`` gives the model its offline data again (see :meth:`set_dataset`): needed only
        when it was trained on an OfflineData filtered or built in code, otherwise the dataset id is read again
        when training needs it. The offline steps already done are never run again (see :meth:`learn`)."""
        check_model_file(cls, path)
        check_saved_by(cls, path, custom_objects)
        check_spaces_load(path, custom_objects)
        if isinstance(env, str):
            env = gym.make(env)
        check_not_vec_normalized(env)
        model = super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        if isinstance(getattr(model, "sampler_state", None), th.Tensor):
            model._restore_sampler_state(model.sampler_state)
        if not _saved_with(path, "offline_steps_done"):  # a zip from before the count: its timesteps tell
            model.offline_steps_done = min(model.num_timesteps, model.offline_steps)
        if dataset is not None:
            model.set_dataset(dataset)
        return model
