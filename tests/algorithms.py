"""The algorithms every shared test runs: a new algorithm adds itself here, not copies of the tests."""

from sb3_offline import IQL

# (class, constructor kwargs small enough for a test)
MODEL_LIST = [
    (IQL, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}),
]
