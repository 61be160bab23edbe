"""The algorithms every shared test runs: a new algorithm adds itself here, not copies of the tests."""

from sb3_offline import AFU, CQL, EDAC, IQL, SACN, CalQL

# (class, constructor kwargs small enough for a test)
MODEL_LIST = [
    (IQL, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}),
    (EDAC, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32, "n_critics": 3}),
    (SACN, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32, "n_critics": 2}),
    (CQL, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32, "n_actions": 2, "lagrange": True}),
    (CalQL, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32, "n_actions": 2}),
    (AFU, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32}),
    (AFU, {"policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 32, "variant": "beta"}),
]
