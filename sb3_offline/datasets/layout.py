"""The packed transition row, defined once: what :class:`~sb3_offline.datasets.loading.OfflineData` holds and what
the replay buffer (:class:`~sb3_offline.common.buffers.OfflineReplayBuffer`) stores and samples.

A row is ``[observation (d), next observation (d), action (a), reward, terminated, truncated, MC return]``, float32, so
one row gather fetches every field of a batch.

Image observations (a ``uint8`` Box of shape ``[C, H, W]`` or ``[H, W, C]``, Atari's frames) are not packed as floats:
they are kept once each, as ``uint8`` frames beside the rows, and a row's observation and next observation are the
indices of their frames (one column each, exact in float32 up to 2**24 frames). An episode of ``T`` steps holds
``T + 1`` frames, so a frame is stored once whether it is a row's observation or the one before's next observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import VecTransposeImage

# The scalar fields after the observation, next observation and action blocks, in their order.
SCALARS = ("rewards", "terminations", "truncations", "mc_returns")


@dataclass(frozen=True)
class PackedLayout:
    """Where each field sits in a packed row, for observations of ``obs_dim`` and actions of ``act_dim`` entries."""

    obs_dim: int
    act_dim: int

    @classmethod
    def of(cls, observation_space: spaces.Box, action_space: spaces.Space) -> PackedLayout:
        """A Discrete action takes one column: its index, as a float; an image observation one column: its frame's
        index (see the module's docstring)."""
        act_dim = 1 if isinstance(action_space, spaces.Discrete) else int(action_space.shape[0])
        obs_dim = 1 if is_image_observation(observation_space) else int(observation_space.shape[0])
        return cls(obs_dim, act_dim)

    @property
    def width(self) -> int:
        return 2 * self.obs_dim + self.act_dim + len(SCALARS)

    @property
    def slices(self) -> dict[str, slice]:
        """Each field's columns (a scalar field is a slice of one column)."""
        d, a = self.obs_dim, self.act_dim
        out = {"observations": slice(0, d), "next_observations": slice(d, 2 * d), "actions": slice(2 * d, 2 * d + a)}
        for k, name in enumerate(SCALARS):
            out[name] = slice(2 * d + a + k, 2 * d + a + k + 1)
        return out

    def columns(self, packed: Any) -> dict[str, Any]:
        """Views of ``packed`` (numpy or torch, rows x width) by field, every one 2-D (a scalar field as ``[n, 1]``)."""
        return {name: packed[:, s] for name, s in self.slices.items()}

    def fields(self, packed: Any) -> dict[str, Any]:
        """Views of ``packed`` by field, the scalar fields as vectors ``[n]``."""
        return {name: packed[:, s.start] if name in SCALARS else packed[:, s] for name, s in self.slices.items()}


def is_image_observation(space: spaces.Space) -> bool:
    """A ``uint8`` Box of 3 dimensions with bounds 0 and 255 (SB3's image space, any number of channels)."""
    return is_image_space(space, check_channels=False)


def channels_first(space: spaces.Box) -> spaces.Box:
    """The image space as SB3's policies take it, ``[C, H, W]``: what SB3's ``VecTransposeImage`` makes of an
    ``[H, W, C]`` space (and SB3's algorithms of an env giving one); other spaces are returned as they are."""
    if is_image_space(space) and not is_image_space_channels_first(space):
        return VecTransposeImage.transpose_space(space)
    return space
