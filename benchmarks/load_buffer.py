"""Loading 1M transitions (obs 17, act 6, 1000-step episodes, hdf5) into the OfflineReplayBuffer, against a bare
``iterate_episodes()`` copy into preallocated arrays, in the same run; and the peak memory above the imports.

    python benchmarks/load_buffer.py [--transitions 1000000]

Each measurement runs in a fresh subprocess; its peak memory is the peak of what it allocated (tracemalloc)
after the imports. Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

DATASET_ID = "bench/halfcheetah-shaped/random-v0"


def make_dataset(n: int, episode_len: int = 1000) -> None:
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    from sb3_offline.datasets import write_dataset

    rng = np.random.default_rng(0)
    episodes = []
    for k in range(n // episode_len):
        episodes.append(
            EpisodeBuffer(
                id=k,
                observations=rng.standard_normal((episode_len + 1, 17)),
                actions=rng.uniform(-1, 1, (episode_len, 6)).astype(np.float32),
                rewards=rng.standard_normal(episode_len),
                terminations=np.zeros(episode_len, bool),
                truncations=np.r_[np.zeros(episode_len - 1, bool), True],
            )
        )
    write_dataset(DATASET_ID, episodes, gym.make("HalfCheetah-v5").spec, overwrite=True)


def measure(kind: str, trace: bool) -> dict:
    """Runs in the subprocess: the time (untraced) or the peak allocation (traced) of one way of loading."""
    import minari
    import torch  # noqa: F401  (imports count as the baseline for both ways)

    from sb3_offline.common.buffers import OfflineReplayBuffer
    from sb3_offline.datasets import load_offline_data

    # numpy's allocations are traced, so the peak counts every array made while loading (h5py's own C buffers
    # are not, in either way of loading).
    if trace:
        tracemalloc.start()
    start = time.perf_counter()
    if kind == "bare":
        ds = minari.load_dataset(DATASET_ID)
        n = ds.total_steps
        obs, nxt = np.empty((n, 17), np.float32), np.empty((n, 17), np.float32)
        act, rew = np.empty((n, 6), np.float32), np.empty(n, np.float32)
        term, trunc = np.empty(n, np.float32), np.empty(n, np.float32)
        pos = 0
        for ep in ds.iterate_episodes():
            t = len(ep.rewards)
            obs[pos : pos + t], nxt[pos : pos + t] = ep.observations[:-1], ep.observations[1:]
            act[pos : pos + t], rew[pos : pos + t] = ep.actions, ep.rewards
            term[pos : pos + t], trunc[pos : pos + t] = ep.terminations, ep.truncations
            pos += t
        nbytes = sum(a.nbytes for a in (obs, nxt, act, rew, term, trunc))
    else:
        data = load_offline_data(DATASET_ID)
        buffer = OfflineReplayBuffer(1, data.observation_space, data.action_space, "cpu", offline_data=data)
        n, nbytes = buffer.n_offline, data.packed.nbytes
    elapsed = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1] if trace else None
    return {"kind": kind, "transitions": int(n), "seconds": elapsed, "array_bytes": int(nbytes), "peak_above_imports": peak}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--transitions", type=int, default=1_000_000)
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    parser.add_argument("--trace", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure, args.trace)))
        return
    root = tempfile.mkdtemp(prefix="sb3-offline-bench-")
    env = {**os.environ, "MINARI_DATASETS_PATH": root}
    os.environ["MINARI_DATASETS_PATH"] = root
    t = time.perf_counter()
    make_dataset(args.transitions)
    made = time.perf_counter() - t

    def run(kind, *flags):
        out = subprocess.run(
            [sys.executable, __file__, "--measure", kind, *flags], capture_output=True, text=True, env=env, check=True
        )
        return json.loads(out.stdout.strip().splitlines()[-1])

    rows = {}
    for kind in ("bare", "buffer", "bare", "buffer", "bare", "buffer"):  # interleaved, best of three: the machine is shared
        row = run(kind)
        if kind not in rows or row["seconds"] < rows[kind]["seconds"]:
            rows[kind] = row
    bare, ours = rows["bare"], rows["buffer"]
    bare["peak_above_imports"] = run("bare", "--trace")["peak_above_imports"]
    ours["peak_above_imports"] = run("buffer", "--trace")["peak_above_imports"]
    print(
        json.dumps(
            {
                "benchmark": "load_buffer",
                "transitions": ours["transitions"],
                "dataset_write_seconds": made,
                "bare_iterate_episodes_seconds": bare["seconds"],
                "offline_replay_buffer_seconds": ours["seconds"],
                "time_ratio": ours["seconds"] / bare["seconds"],
                "buffer_array_bytes": ours["array_bytes"],
                "buffer_peak_bytes_above_imports": ours["peak_above_imports"],
                "memory_ratio": ours["peak_above_imports"] / ours["array_bytes"],
                "bare_peak_bytes_above_imports": bare["peak_above_imports"],
                "targets": {"time_ratio_max": 1.3, "memory_ratio_max": 1.5},
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
