"""Maintainers: train the seed-0 behaviour of the pinned recipes and write what the package ships for them.

    python scripts/pin_recipes.py pendulum mountaincar-continuous

writes sb3_offline/datasets/pinned/<env>/ (medium.zip, expert.zip, replay.npz, scores.json, reference.json) and
prints the size of each file and the time taken, as JSON. ``--references-only`` keeps the shipped behaviour and
writes only reference.json again (after a change of how the recipes are collected). ``--trained`` pins the seed-0
behaviour trained already under the datasets root (``build_behaviour(env, 0)``) instead of training one. Users never
run this: building
a pinned recipe is only a seeded collection from these files.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import torch as th

from sb3_offline.datasets.recipes import PINNED_DIR, pin_behaviour, write_reference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("envs", nargs="+", help="recipe env keys, e.g. pendulum mountaincar-continuous")
    parser.add_argument("--out", default=PINNED_DIR)
    parser.add_argument("--references-only", action="store_true", help="keep the behaviour; rewrite reference.json")
    parser.add_argument("--trained", action="store_true", help="pin the behaviour trained already under the datasets root")
    args = parser.parse_args()
    th.set_num_threads(1)
    report = {}
    for env_key in args.envs:
        start = time.time()
        if args.references_only:
            folder = write_reference(env_key, args.out)
        else:
            folder = pin_behaviour(env_key, args.out, trained=args.trained)
        report[env_key] = {
            "seconds": round(time.time() - start, 1),
            "bytes": {name: os.path.getsize(os.path.join(folder, name)) for name in sorted(os.listdir(folder))},
        }
        print(json.dumps({env_key: report[env_key]}), flush=True)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
