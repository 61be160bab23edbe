import pytest
import torch as th
from algorithms import ONLINE_IDS, ONLINE_LIST


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_seeded_runs_are_identical(cls, kwargs, pendulum_small):
    def run(seed):
        model = cls(
            "MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=40, online_steps=30, seed=seed, **kwargs
        )
        model.learn()
        return model.policy.state_dict()

    a, b, c = run(7), run(7), run(8)
    assert all(th.equal(a[k], b[k]) for k in a)
    assert not all(th.equal(a[k], c[k]) for k in a)
