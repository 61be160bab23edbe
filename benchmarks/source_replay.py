"""What keeping an offline-to-online source in its run folder costs, and whether playing it again gives the same
bytes: the size of the folder's ``source.npz`` and the time to write the source again from it (into a temporary
datasets root, one torch thread), with both sha256. Prints JSON.

    python benchmarks/source_replay.py results/offline-to-online-LunarLanderContinuous-v3
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np
import torch as th


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", help="a run folder that keeps its source (source.npz)")
    args = parser.parse_args()
    th.set_num_threads(1)
    from sb3_offline.experiments.offline_to_online import SOURCE_FILE, replay_source
    from sb3_offline.run import dataset_summary

    path = os.path.join(args.folder, SOURCE_FILE)
    with np.load(path) as saved:
        about = json.loads(str(saved["about"]))
        transitions = int(saved["lengths"].sum())
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        start = time.perf_counter()
        dataset = replay_source(path)  # raises when the bytes differ
        seconds = time.perf_counter() - start
        sha = dataset_summary(dataset)["sha256"]
    print(json.dumps({"source": about["dataset"], "bytes": os.path.getsize(path), "transitions": transitions,
                      "replay_seconds": round(seconds, 1), "sha256_kept": about["sha256"], "sha256_played": sha,
                      "same": sha == about["sha256"]}, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
