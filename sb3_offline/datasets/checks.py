"""What bad data gets, before any training starts: one exception (:class:`DatasetError`) naming the problem, where it
is (the dataset, the field, the first row) and the fix. Transitions with NaN or inf, actions outside their space, or
spaces the algorithms do not take (the loader, :mod:`.loading`, and the writer, :mod:`.collect`, both check)."""

from __future__ import annotations

import warnings

import numpy as np
from gymnasium import spaces

from sb3_offline.datasets.layout import PackedLayout, is_image_observation
from sb3_offline.datasets.wrappers import flat_observation_space, observation_leaves

FIELDS = ("observations", "actions", "rewards", "next_observations", "terminations", "truncations")


class DatasetError(ValueError):
    """A dataset that cannot be trained on: the message names the problem and the fix."""


# Out-of-bounds actions in a dataset: clipped with a warning up to this fraction of the transitions, refused above it
# (and refused whatever their number when one lies farther outside than the width of the box: not a rounding slip).
MAX_OUT_OF_BOUNDS_FRACTION = 0.01


def _first_at(row: int, episode_ends: np.ndarray | None) -> str:
    """`` (the first at episode k, step t)`` of a transition row, or nothing without the episode ends."""
    if episode_ends is None:
        return ""
    k = int(np.searchsorted(episode_ends, row, side="right"))
    return f" (the first at episode {k}, step {row - (int(episode_ends[k - 1]) if k else 0)})"


def check_discrete_actions(actions: np.ndarray, action_space: spaces.Discrete, where: str,
                           episode_ends: np.ndarray | None = None, fix: str = "Clean the actions.") -> int:
    """Every action of a Discrete space is one of its ``n`` indices (``start`` .. ``start + n - 1``); refused
    otherwise, naming the first. Returns 0 (nothing is clipped)."""
    values = actions.reshape(len(actions), -1)[:, 0].astype(np.float64) - int(action_space.start)
    bad = (values != np.round(values)) | (values < 0) | (values >= action_space.n)
    if bad.any():
        first = int(np.argmax(bad))
        raise DatasetError(
            f"{where}: {int(bad.sum())} of {len(actions)} transitions have actions that are not indices of "
            f"{action_space}, e.g. {actions.reshape(len(actions), -1)[first, 0]!r}{_first_at(first, episode_ends)}. {fix}"
        )
    return 0


def check_action_bounds(
    actions: np.ndarray,
    action_space: spaces.Space,
    where: str,
    episode_ends: np.ndarray | None = None,
    fix: str = "Clean the actions (or fix the dataset's action space).",
) -> int:
    """Count the actions outside the action space (beyond a 1e-5 relative tolerance); warn or refuse.

    :param episode_ends: the transitions' episode ends (see :class:`OfflineData`): the message then names the
        episode and step of the first action out of bounds.
    :return: the number of transitions whose action is out of bounds (they are clipped when scaled).
    :raises DatasetError: more than :data:`MAX_OUT_OF_BOUNDS_FRACTION` of them, or one farther outside than the
        box's width.
    """
    if isinstance(action_space, spaces.Discrete):
        return check_discrete_actions(actions, action_space, where, episode_ends, fix)
    low = action_space.low.astype(np.float64)
    high = action_space.high.astype(np.float64)
    width = np.where(high > low, high - low, 1.0)  # a zero-width dimension: compared in absolute terms
    count, largest, worst_ratio, first = 0, 0.0, 0.0, None
    for i in range(0, len(actions), 65536):
        block = actions[i : i + 65536].astype(np.float64)
        over = np.maximum(block - high, low - block)
        out = over > 1e-5 * width
        rows = out.any(axis=1)
        count += int(rows.sum())
        if out.any():
            largest = max(largest, float(over[out].max()))
            worst_ratio = max(worst_ratio, float((over / width).max()))
            first = i + int(np.argmax(rows)) if first is None else first
    if count == 0:
        return 0
    fraction = count / len(actions)
    message = (
        f"{where}: {count} of {len(actions)} transitions ({fraction:.2%}) have actions outside the action space "
        f"[{np.round(low, 4).tolist()}, {np.round(high, 4).tolist()}], by up to {largest:.4g}{_first_at(first, episode_ends)}"
    )
    if fraction > MAX_OUT_OF_BOUNDS_FRACTION or worst_ratio > 1.0:
        raise DatasetError(
            f"{message}. Refused: more than {MAX_OUT_OF_BOUNDS_FRACTION:.0%} of the transitions, or an action farther "
            f"outside than the width of the box, is not rounding. {fix}"
        )
    warnings.warn(f"{message}; they are clipped to the bounds when loaded.", stacklevel=4)
    return count


def check_transitions(
    packed: np.ndarray,
    episode_ends: np.ndarray,
    observation_space: spaces.Box,
    action_space: spaces.Box,
    where: str,
    fix: str | None = None,
) -> int:
    """The rule a dataset's transitions must pass, applied when one is loaded (:func:`read_offline_data`) and
    before one is collected is written (:func:`check_episodes`): every value of :data:`FIELDS` finite, then the
    actions within the action space (:func:`check_action_bounds`: a few near misses are clipped, with a warning).

    :param packed: the transitions in the packed layout (see :func:`pack_episodes`), actions not yet scaled.
    :param observation_space: the flat observation Box.
    :param fix: what to do, at the end of an error (default: clean the dataset).
    :return: the number of transitions whose action is out of bounds (clipped when loaded).
    :raises DatasetError: naming the field, the count of bad values and the episode and step of the first.
    """
    layout = PackedLayout.of(observation_space, action_space)
    arrays = layout.fields(packed)
    stored = layout.slices["mc_returns"].start  # the columns before the MC returns, which the buffer fills later
    n = len(packed)
    # Checked in blocks (a mask of the whole array would cost a byte per value); counted per field only on failure.
    if not all(np.isfinite(packed[i : i + 65536, :stored]).all() for i in range(0, n, 65536)):
        for name in FIELDS:
            finite = np.isfinite(arrays[name])
            bad = int(finite.size - np.count_nonzero(finite))
            if bad:
                first = int(np.argmin(finite.reshape(n, -1).all(axis=1)))
                raise DatasetError(
                    f"{where}: field {name!r} holds {bad} NaN or inf values{_first_at(first, episode_ends)}; "
                    f"{fix or 'clean the dataset first.'}"
                )
    if fix is None:
        return check_action_bounds(arrays["actions"], action_space, where, episode_ends)
    return check_action_bounds(arrays["actions"], action_space, where, episode_ends, fix[:1].upper() + fix[1:])


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space, where: str, discrete: bool = False) -> None:
    """Refuse the spaces this project does not support yet, with the reason; ``discrete``: Discrete actions are
    supported (datasets, and the discrete-action algorithms), otherwise refused with a pointer to those.

    ``Dict`` observations are accepted when every entry is a Box, a Discrete or a Text: they are flattened (see
    :mod:`sb3_offline.datasets.wrappers`: Box entries raveled, Discrete ones one-hot, Text ones left out) and the flat
    Box is checked like any other.
    """
    if isinstance(observation_space, spaces.Dict):
        try:
            leaves = observation_leaves(observation_space)
        except ValueError as e:
            raise DatasetError(f"{where} has Dict observations that cannot be flattened: {e}") from e
        if not leaves:
            raise DatasetError(f"{where} has Dict observations with no entry to train on ({observation_space}).")
        observation_space = flat_observation_space(observation_space)
    if isinstance(observation_space, spaces.Tuple):
        raise DatasetError(
            f"{where} has Tuple observations: only Box (and Dict, flattened) observations are supported yet. "
            "Flatten them (gymnasium.wrappers.FlattenObservation) before collecting the dataset."
        )
    if not isinstance(observation_space, spaces.Box):
        raise DatasetError(f"{where} has {observation_space} observations: only Box observations are supported yet.")
    if is_image_observation(observation_space):
        if not discrete:
            raise DatasetError(
                f"{where} has image observations {observation_space}: the discrete-action algorithms take them (their "
                "CnnPolicy, as SB3's DQN); this algorithm's networks take flat (1-D) observations."
            )
    elif len(observation_space.shape) != 1:
        raise DatasetError(
            f"{where} has observations of shape {observation_space.shape}: only flat (1-D) Box observations, Dict ones "
            "(flattened) and uint8 images (a Box of 3 dimensions, bounds 0 and 255: Atari's frames) are supported. "
            "Flatten other ones (gymnasium.wrappers.FlattenObservation) before collecting the dataset."
        )
    if isinstance(action_space, spaces.Discrete):
        if int(action_space.start) != 0:
            raise DatasetError(
                f"{where} has Discrete actions starting at {action_space.start} ({action_space}): only Discrete spaces "
                "from 0 are supported yet (SB3's DQN assumes them)."
            )
        if not discrete:
            raise DatasetError(
                f"{where} has Discrete actions ({action_space}): this algorithm takes continuous Box actions; for "
                "Discrete ones use DiscreteCQL (sb3_offline.discrete)."
            )
        return
    if not isinstance(action_space, spaces.Box):
        raise DatasetError(
            f"{where} has {type(action_space).__name__} actions ({action_space}): only Box and Discrete actions "
            "are supported yet."
        )
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise DatasetError(f"{where} has an unbounded action space {action_space}: actions cannot be scaled to [-1, 1].")


def check_observation_shape(values, wanted: tuple[int, ...], space: spaces.Space, where: str, k: int) -> None:
    """An episode's observations must have the width its dataset's observation space gives (``wanted`` per step)."""
    shape = np.asarray(values).shape[1:]
    if shape != wanted and np.prod(shape) != np.prod(wanted):
        raise DatasetError(f"{where}: episode {k}'s observations have shape {shape} per step, and the dataset's "
                           f"observation space {space} gives {wanted}: the data and its metadata disagree (collect it "
                           "again, or fix its observation_space).")  # fmt: skip
