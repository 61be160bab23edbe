"""What the experiment runner costs: a cell in the local pool or on Ray against the same training run alone.

    python benchmarks/runner_overhead.py [--steps 3000] [--algo sac] [--env Pendulum-v1]

Prints JSON:
- ``alone_seconds``: one cell trained in this process, one torch thread, nothing else running;
- ``pool``: the same cell twice at once in the local pool (2 workers, one torch thread each), with each cell's own
  seconds, their ratio to ``alone_seconds`` and the pool's wall time (2 cells on 2 cores: about one cell's time);
- ``ray``: the same on a local Ray instance, with its wall time beyond the pool's, per cell (start-up included).

Each cell reports its own training seconds, so the ratios compare training time; the wall times add start-up.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import torch as th

from sb3_offline.experiments.cell import Cell
from sb3_offline.experiments.runner import run_experiment
from sb3_offline.experiments.training import train_cell


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--algo", default="sac")
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--no-ray", action="store_true")
    args = parser.parse_args()
    th.set_num_threads(1)
    os.environ["OMP_NUM_THREADS"] = "1"
    cells = [Cell("uniform", args.algo, seed, args.steps, env=args.env, eval_freq=args.steps, eval_episodes=1)
             for seed in (0, 1)]  # fmt: skip
    alone = train_cell(cells[0])["result"]["seconds"]
    out: dict = {"cell": f"{args.algo} on {args.env}, uniform protocol, {args.steps} steps", "alone_seconds": alone,
                 "cores": os.cpu_count()}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        start = time.time()
        run_experiment(cells, os.path.join(tmp, "pool"), jobs=2, progress=False)
        wall = time.time() - start
        seconds = [json.load(open(os.path.join(tmp, "pool", "cells", c.name, "result.json")))["seconds"] for c in cells]
        out["pool"] = {"cell_seconds": seconds, "cell_vs_alone": [round(s / alone, 3) for s in seconds],
                       "wall_seconds": round(wall, 2)}  # fmt: skip
        if not args.no_ray:
            start = time.time()
            run_experiment(cells, os.path.join(tmp, "ray"), jobs=2, progress=False, ray_address="local")
            ray_wall = time.time() - start
            seconds = [json.load(open(os.path.join(tmp, "ray", "cells", c.name, "result.json")))["seconds"] for c in cells]
            out["ray"] = {"cell_seconds": seconds, "cell_vs_alone": [round(s / alone, 3) for s in seconds],
                          "wall_seconds": round(ray_wall, 2),
                          "extra_wall_per_cell_vs_pool": round((ray_wall - wall) / len(cells), 2)}  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
