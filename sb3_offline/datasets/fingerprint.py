"""Dataset fingerprints: what a dataset is, in a few numbers, so that two builds of one recipe can be compared.

A fingerprint holds the episode lengths and returns, the array shapes and a sha256 of the data. Two builds match
when the lengths and shapes are equal and every episode return agrees within :data:`RETURN_RTOL` /
:data:`RETURN_ATOL`. A policy's inference on another processor rounds differently, and Pendulum and MountainCar amplify
the difference over an episode, so the hash alone would be too strict for data rolled out there (the pinned recipes
play recorded actions again, or compute HalfCheetah's on a float64 grid that processors agree on, and a whole build
of one is also compared by its hash). A build at reduced size is
compared with the first episodes of the reference (episode ``k`` is seeded with ``seed + k``, so the first episodes
do not depend on the size); its last, cut episode is compared only in length.
"""

from __future__ import annotations

import hashlib
import zlib
from collections.abc import Sequence
from typing import Any

import numpy as np

FINGERPRINT_KEY = "sb3_offline_fingerprint"
RETURN_RTOL = 1e-3
RETURN_ATOL = 1e-2
FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


def _rows(value: Any) -> np.ndarray:
    """A field as one array; a dict one (Dict observations) as its entries side by side, in sorted key order (the
    order Minari's hdf5 files give them back in), one row per step; a Text entry (strings) as the CRC-32 of each."""
    if isinstance(value, (list, tuple, np.ndarray)) and len(value) and isinstance(value[0], (str, bytes)):
        return np.array([zlib.crc32(v if isinstance(v, bytes) else str(v).encode()) for v in value], dtype=np.float64)
    if isinstance(value, dict):
        parts = [_rows(value[key]) for key in sorted(value)]
        return np.concatenate([p.reshape(len(p), -1).astype(np.float64) for p in parts], axis=1)
    return np.asarray(value)


def _as_dict(episode: Any) -> dict[str, np.ndarray]:
    return {name: _rows(getattr(episode, name) if not isinstance(episode, dict) else episode[name]) for name in FIELDS}


class Fingerprinter:
    """A fingerprint built episode by episode, as a loader reads them (:meth:`add` gives the episode back, so it can
    sit in a generator between the reader and the packer); :meth:`result` is :func:`fingerprint`'s dict."""

    def __init__(self):
        self.digest = hashlib.sha256()
        self.lengths: list[int] = []
        self.returns: list[float] = []
        self.first: dict[str, np.ndarray] | None = None

    def add(self, episode: Any) -> Any:
        ep = _as_dict(episode)
        self.first = self.first or ep
        self.lengths.append(len(ep["rewards"]))
        self.returns.append(round(float(np.sum(ep["rewards"], dtype=np.float64)), 6))
        for name in FIELDS:
            self.digest.update(np.ascontiguousarray(ep[name], dtype=np.float32).tobytes())
        return episode

    def result(self) -> dict[str, Any]:
        if self.first is None:
            raise ValueError("no episodes to fingerprint")
        return {
            "total_steps": int(sum(self.lengths)),
            "n_episodes": len(self.lengths),
            "observation_shape": list(self.first["observations"].shape[1:]),
            "action_shape": list(self.first["actions"].shape[1:]),
            "episode_lengths": list(self.lengths),
            "episode_returns": list(self.returns),
            "sha256": self.digest.hexdigest(),
        }


def fingerprint(episodes: Sequence[Any]) -> dict[str, Any]:
    """The fingerprint of a list of episodes (Minari ``EpisodeBuffer`` / ``EpisodeData`` or dicts of arrays)."""
    prints = Fingerprinter()
    for episode in episodes:
        prints.add(episode)
    return prints.result()


def dataset_fingerprint(dataset: Any) -> dict[str, Any]:
    """The fingerprint of a ``MinariDataset`` (from its episodes)."""
    return fingerprint(list(dataset.iterate_episodes()))


def compare(built: dict[str, Any], reference: dict[str, Any]) -> list[str]:
    """The differences between a build's fingerprint and the reference's; an empty list when they match."""
    problems = []
    for key in ("observation_shape", "action_shape"):
        if built[key] != reference[key]:
            problems.append(f"{key} {built[key]} vs {reference[key]}")
    full = built["total_steps"] == reference["total_steps"]
    lengths, ref_lengths = built["episode_lengths"], reference["episode_lengths"]
    if len(lengths) > len(ref_lengths) or built["total_steps"] > reference["total_steps"]:
        problems.append(
            f"{built['total_steps']} steps in {len(lengths)} episodes vs {reference['total_steps']} in {len(ref_lengths)}"
        )
        return problems
    whole = len(lengths) if full else len(lengths) - 1  # a reduced build cuts its last episode
    if lengths[:whole] != ref_lengths[:whole] or (not full and lengths[-1] > ref_lengths[len(lengths) - 1]):
        bad = next((k for k in range(len(lengths)) if lengths[k] != ref_lengths[k]), len(lengths) - 1)
        problems.append(f"episode {bad} has {lengths[bad]} steps vs {ref_lengths[bad]}")
    returns = np.asarray(built["episode_returns"][:whole])
    ref_returns = np.asarray(reference["episode_returns"][:whole])
    if len(returns) == len(ref_returns):
        off = ~np.isclose(returns, ref_returns, rtol=RETURN_RTOL, atol=RETURN_ATOL)
        if off.any():
            k = int(np.flatnonzero(off)[0])
            problems.append(
                f"{int(off.sum())} of {len(returns)} episode returns differ beyond rtol {RETURN_RTOL} / atol {RETURN_ATOL} "
                f"(first: episode {k}, {returns[k]:.6g} vs {ref_returns[k]:.6g})"
            )
    return problems


def summary(fp: dict[str, Any]) -> dict[str, Any]:
    """The short form results record: the hash, the size and the mean return."""
    return {
        "sha256": fp["sha256"],
        "total_steps": fp["total_steps"],
        "n_episodes": fp["n_episodes"],
        "mean_return": float(np.mean(fp["episode_returns"])),
    }
