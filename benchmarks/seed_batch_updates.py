"""Seeds side by side (``SeedBatch``) against separate one-seed runs: gradient updates per second *per seed*, one
torch thread, the study's 2x256 networks, on HalfCheetah-shaped data (obs 17, act 6, 100k rows), batch 256.

    python benchmarks/seed_batch_updates.py [--steps 20] [--ks 1 2 5 10] [--algos iql afu sacn edac calql] [--pairs 2]
        [--compile]

For each algorithm and ``K``: a one-seed model and a ``SeedBatch`` of ``K`` seeds, both through their own offline
training loop (``learn``: sampling, update, bookkeeping), timed in pairs (one-seed, then batched). ``K`` separate
runs take ``K`` times one run's time, so the one-seed rate is the per-seed rate of separate runs; the batched
per-seed rate is ``K * steps / time``. ``speedup`` is their ratio, pair by pair (the issue's goal on this CPU:
>= 1.3 at ``K = 5``). With ``--compile``, each pair also times a ``SeedBatch(..., torch_compile=True)`` (compiled
before the timing), and ``compile_speedup`` is its rate over the eager batch's. Prints one JSON line per
(algorithm, K) and a summary.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch as th
from common import synthetic_data
from stable_baselines3.common.logger import configure

from sb3_offline import AFU, EDAC, IQL, SACN, CalQL, SeedBatch

ALGORITHMS = {
    "iql": (IQL, {}),
    "afu": (AFU, {}),
    "sacn": (SACN, {"n_critics": 2}),
    "edac": (EDAC, {"n_critics": 10}),
    "calql": (CalQL, {}),
}


def _timed(fn, steps: int) -> float:
    start = time.perf_counter()
    fn(steps)
    return time.perf_counter() - start


def measure(name: str, k: int, steps: int, pairs: int, data, device: str = "cpu", compiled: bool | str = False) -> dict:
    """``compiled``: also time the batch under ``torch_compile=compiled`` (True, or a torch.compile mode's name)."""
    cls, extra = ALGORITHMS[name]
    kwargs = {"dataset": data, "offline_steps": 10**9, "batch_size": 256, "device": device,
              "policy_kwargs": {"net_arch": [256, 256]}, **extra}  # fmt: skip
    single = cls("MlpPolicy", None, seed=0, **kwargs)
    single.set_logger(configure(None, []))
    batch = SeedBatch(cls, list(range(k)), **kwargs)
    batch.driver.set_logger(configure(None, []))
    single.learn(3)
    batch.learn(3)
    if compiled:
        batch_c = SeedBatch(cls, list(range(k)), torch_compile=compiled, **kwargs)
        batch_c.driver.set_logger(configure(None, []))
        start = time.perf_counter()
        batch_c.learn(3)
        compile_seconds = time.perf_counter() - start
    compiled_rates = []
    ratios, single_rates, batched_rates = [], [], []
    sync = th.cuda.synchronize if str(single.device).startswith("cuda") else (lambda: None)

    def timed(fn) -> float:
        sync()
        seconds = _timed(fn, steps)
        sync()
        return seconds

    for _ in range(pairs):
        t_single = timed(lambda n: single.learn(n, reset_num_timesteps=False))
        t_batched = timed(lambda n: batch.driver.learn(n, reset_num_timesteps=False))
        single_rates.append(steps / t_single)
        batched_rates.append(k * steps / t_batched)
        ratios.append(batched_rates[-1] / single_rates[-1])
        if compiled:
            compiled_rates.append(k * steps / timed(lambda n: batch_c.driver.learn(n, reset_num_timesteps=False)))
    extra_fields = {}
    if compiled:
        gains = [c / b for c, b in zip(compiled_rates, batched_rates)]
        extra_fields = {"compile_seconds": round(compile_seconds, 1),
                        "compiled_updates_per_s_per_seed": statistics.median(compiled_rates),
                        "compile_speedup_pairs": [round(g, 3) for g in gains],
                        "compile_speedup": statistics.median(gains)}  # fmt: skip
    return {"algorithm": name, "K": k, "device": str(single.device), "threads": th.get_num_threads(), "steps": steps,
            "batched_step_seconds": statistics.median(k / r for r in batched_rates),
            "one_seed_updates_per_s": statistics.median(single_rates),
            "batched_updates_per_s_per_seed": statistics.median(batched_rates),
            "speedup_pairs": [round(r, 3) for r in ratios], "speedup": statistics.median(ratios), **extra_fields}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--pairs", type=int, default=2)
    parser.add_argument("--ks", type=int, nargs="+", default=[1, 2, 5, 10])
    parser.add_argument("--algos", nargs="+", default=list(ALGORITHMS), choices=list(ALGORITHMS))
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--compile", action="store_true", help="also time the batched update under torch_compile")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.compile:  # every measured batch compiles its own step: let dynamo keep them all (its default keeps 8)
        import torch._dynamo

        torch._dynamo.config.recompile_limit = 256
    data = synthetic_data()
    rows = []
    for name in args.algos:
        for k in args.ks:
            rows.append(measure(name, k, args.steps, args.pairs, data, compiled=args.compile))
            print(json.dumps(rows[-1]), flush=True)
    summary = {f"{r['algorithm']}@K={r['K']}": round(r["speedup"], 3) for r in rows}
    print(json.dumps({"speedup_per_seed": summary}))
    if args.compile:
        print(json.dumps({"compile_speedup": {f"{r['algorithm']}@K={r['K']}": round(r["compile_speedup"], 3)
                                              for r in rows}}))  # fmt: skip


if __name__ == "__main__":
    main()
