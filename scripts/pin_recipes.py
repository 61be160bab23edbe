"""Maintainers: train the seed-0 behaviour of the pinned recipes and write what the package ships for them.

    python scripts/pin_recipes.py pendulum mountaincar-continuous

writes sb3_offline/datasets/pinned/<env>/ (medium.zip, expert.zip, replay.npz, scores.json, rollouts.npz,
reference.json; no rollouts.npz for an env whose collections act on the float64 grid, ``action_grid_bits``:
HalfCheetah) and prints the size of each file and the time taken, as JSON. ``--references-only`` keeps the shipped
behaviour and writes only reference.json again (after a change of how the recipes are built from these files; medium
and expert play rollouts.npz, so a change of how a checkpoint collects needs ``--record-rollouts``, except on the
grid, where the build computes them). ``--record-rollouts`` keeps the checkpoints, rolls them out here to record
rollouts.npz (the medium and expert collections' actions) again, writes reference.json, and prints for each kind
whether its bytes are the previous reference's (``same_bytes``): on a machine that rounds the checkpoints' arithmetic
otherwise they may not be, and then it puts the files back and fails unless ``--accept-new-bytes`` is given (every
stored result on the old bytes would then name other data).
``--trained`` pins the seed-0 behaviour trained already under the datasets root (``build_behaviour(env, 0)``) instead
of training one. Users never run this: building a pinned recipe is only a seeded replay of these files (HalfCheetah's
medium and expert: a seeded float64 rollout of its checkpoints).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import torch as th

from sb3_offline.datasets.pinning import pin_behaviour, record_rollouts, write_reference
from sb3_offline.datasets.references import PINNED_DIR, ROLLOUTS, reference_fingerprints


def _fingerprints(folder: str) -> dict[str, str]:
    """Each kind's sha256 in the reference.json of ``folder`` (none where there is none yet)."""
    return {kind: fingerprint["sha256"] for kind, fingerprint in reference_fingerprints(folder).items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("envs", nargs="+", help="recipe env keys, e.g. pendulum mountaincar-continuous")
    parser.add_argument("--out", default=PINNED_DIR)
    how = parser.add_mutually_exclusive_group()
    how.add_argument("--references-only", action="store_true", help="keep the behaviour; rewrite reference.json")
    how.add_argument("--record-rollouts", action="store_true",
                     help="keep the checkpoints; record rollouts.npz again here, then rewrite reference.json")
    parser.add_argument("--accept-new-bytes", action="store_true",
                        help="with --record-rollouts: keep what it wrote even where a kind's bytes moved")  # fmt: skip
    parser.add_argument("--trained", action="store_true", help="pin the behaviour trained already under the datasets root")
    args = parser.parse_args()
    th.set_num_threads(1)
    report = {}
    for env_key in args.envs:
        start = time.time()
        before = _fingerprints(os.path.join(args.out, env_key))
        if args.references_only:
            folder = write_reference(env_key, args.out)
        elif args.record_rollouts:
            folder = os.path.join(args.out, env_key)
            kept = {name: open(os.path.join(folder, name), "rb").read() for name in (ROLLOUTS, "reference.json")
                    if os.path.isfile(os.path.join(folder, name))}  # fmt: skip
            try:
                record_rollouts(folder, env_key)
            except ValueError as e:  # an env whose collections act on the float64 grid records nothing
                sys.exit(f"{env_key}: {e}")
            write_reference(env_key, args.out)
            moved = sorted(kind for kind, sha in _fingerprints(folder).items() if before.get(kind) != sha)
            if before and moved and not args.accept_new_bytes:
                for name, data in kept.items():  # every result on the old bytes would be on other data now
                    with open(os.path.join(folder, name), "wb") as f:
                        f.write(data)
                sys.exit(f"{env_key}: recorded here, {', '.join(moved)} would be other bytes than the reference; "
                         "the files are as they were (--accept-new-bytes keeps the new ones)")  # fmt: skip
        else:
            folder = pin_behaviour(env_key, args.out, trained=args.trained)
        report[env_key] = {
            "seconds": round(time.time() - start, 1),
            "bytes": {name: os.path.getsize(os.path.join(folder, name)) for name in sorted(os.listdir(folder))},
        }
        after = _fingerprints(folder)
        if before:
            report[env_key]["same_bytes"] = {kind: before.get(kind) == sha for kind, sha in after.items()}
        print(json.dumps({env_key: report[env_key]}), flush=True)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
