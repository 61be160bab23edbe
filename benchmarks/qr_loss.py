"""The quantile-Huber TD loss of DiscreteQRCQL (``sb3_offline.discrete.qrcql.quantile_huber_td``) against
sb3-contrib's ``quantile_huber_loss`` it replaces: milliseconds per loss and backward on ``[B, N]`` quantiles, one
torch thread, the two alternated in one run; then DiscreteQRCQL's whole update with each (the CQL authors' 200
quantiles, batch 32, a (256, 256) MLP, on a small CartPole dataset). Prints JSON.

    python benchmarks/qr_loss.py [--repeats 50]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import torch as th


def _time(fn, repeats: int) -> float:
    for _ in range(5):
        fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=50)
    args = parser.parse_args()
    th.set_num_threads(1)
    from sb3_contrib.common.utils import quantile_huber_loss

    from sb3_offline.discrete import qrcql

    losses = {"sb3_contrib": lambda c, t: quantile_huber_loss(c, t, sum_over_quantiles=True), "ours": qrcql.quantile_huber_td}
    report: dict = {"loss_ms": {}}
    for rows, n in ((32, 200), (96, 200), (64, 50)):
        target = th.randn(rows, n)
        current = th.randn(rows, n, requires_grad=True)

        def step(loss, current=current, target=target):
            current.grad = None
            loss(current, target).backward()

        ms = {name: _time(lambda loss=loss: step(loss), args.repeats) for name, loss in losses.items()}
        report["loss_ms"][f"B={rows},N={n}"] = {**{k: round(v, 2) for k, v in ms.items()},
                                                 "speedup": round(ms["sb3_contrib"] / ms["ours"], 2)}  # fmt: skip
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        from sb3_offline.datasets import collect_dataset

        dataset = collect_dataset("bench/cartpole/random-v0", "CartPole-v1", "random", n_steps=5000, seed=0)
        model = qrcql.DiscreteQRCQL("MlpPolicy", None, dataset=dataset.id, offline_steps=10**9, seed=0,
                                    policy_kwargs={"net_arch": [256, 256], "n_quantiles": 200})  # fmt: skip
        model.learn(10)
        update = {}
        for name, loss in losses.items():
            qrcql.quantile_huber_td = loss  # the module's name, as DiscreteQRCQL.losses looks it up
            update[name] = _time(lambda: model.train(gradient_steps=1, batch_size=32), args.repeats)
        qrcql.quantile_huber_td = losses["ours"]
        report["update_ms"] = {**{k: round(v, 2) for k, v in update.items()},
                               "speedup": round(update["sb3_contrib"] / update["ours"], 2)}  # fmt: skip
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
