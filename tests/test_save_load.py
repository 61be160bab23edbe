import numpy as np
import pytest
import torch as th
from algorithms import IDS, MODEL_LIST, ONLINE_IDS, ONLINE_LIST


def _params(model):
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


@pytest.mark.parametrize("cls,kwargs", MODEL_LIST, ids=IDS)
def test_loaded_model_continues_as_if_never_stopped(cls, kwargs, pendulum_small, tmp_path):
    th.set_num_threads(1)
    straight = cls("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=60, seed=3, **kwargs)
    straight.learn()
    first = cls("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=60, seed=3, **kwargs)
    first.learn(25)
    first.save(tmp_path / "model")
    loaded = cls.load(tmp_path / "model")
    assert loaded.num_timesteps == 25 and loaded.dataset == pendulum_small.id
    assert loaded.replay_buffer.n_offline == 0  # the dataset is read again only when training needs it
    loaded.learn(reset_num_timesteps=False)  # the rest of the configured schedule
    assert loaded.num_timesteps == 60
    for key, value in _params(straight).items():
        assert th.equal(value, loaded.policy.state_dict()[key]), key
    for s_opt, l_opt in zip(straight._optimizers(), loaded._optimizers(), strict=True):
        s_opt, l_opt = s_opt.state_dict(), l_opt.state_dict()
        assert [g["lr"] for g in s_opt["param_groups"]] == [g["lr"] for g in l_opt["param_groups"]]
        for a, b in zip(s_opt["state"].values(), l_opt["state"].values(), strict=True):
            assert th.equal(a["exp_avg"], b["exp_avg"])


@pytest.mark.parametrize("cls,kwargs", ONLINE_LIST, ids=ONLINE_IDS)
def test_load_with_env_and_predict(cls, kwargs, pendulum_small, tmp_path):
    model = cls("MlpPolicy", "Pendulum-v1", dataset=pendulum_small.id, offline_steps=20, online_steps=10, **kwargs)
    model.learn()
    model.save(tmp_path / "m.zip")
    obs = np.array([[0.5, 0.5, 1.0]], np.float32)
    loaded = cls.load(tmp_path / "m.zip", env="Pendulum-v1")
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.learn(10, reset_num_timesteps=False)
    assert loaded.num_timesteps == 40 and loaded.replay_buffer.n_offline == len(model.replay_buffer.offline)


def _tiny(cls, **kwargs):
    th.set_num_threads(1)
    return cls("MlpPolicy", "Pendulum-v1", offline_steps=0, online_steps=0, policy_kwargs={"net_arch": [8]}, **kwargs)


def test_load_refuses_a_zip_saved_by_another_class_before_building_anything(tmp_path):
    from sb3_offline import AFU, CQL, EDAC, IQL

    _tiny(IQL).save(tmp_path / "iql_model")
    with pytest.raises(ValueError, match=r"saved by IQL \(policy IQLPolicy\): load it with IQL\.load, not AFU\.load"):
        AFU.load(tmp_path / "iql_model.zip")
    _tiny(CQL, lagrange=True).save(tmp_path / "cql_model")  # CQLPolicy is an EDACPolicy, but not EDAC's
    with pytest.raises(ValueError, match=r"saved by CQL or CalQL \(policy CQLPolicy\).*not EDAC\.load"):
        EDAC.load(tmp_path / "cql_model")


def test_classes_that_share_a_policy_load_each_other_s_zips(tmp_path):
    from sb3_offline import CQL, EDAC, SACN, CalQL

    for saver, loader in ((EDAC, SACN), (SACN, EDAC), (CQL, CalQL), (CalQL, CQL)):
        _tiny(saver).save(tmp_path / saver.__name__)
        assert isinstance(loader.load(tmp_path / saver.__name__), loader)


def test_load_of_a_missing_file_names_the_path_given_and_the_file_looked_for(tmp_path):
    from sb3_offline import AFU

    for given in (tmp_path / "nope", tmp_path / "nope.zip"):
        with pytest.raises(FileNotFoundError) as info:
            AFU.load(given)
        message = str(info.value)
        assert f"AFU.load({str(given)!r})" in message and "nope.zip.zip" not in message
        assert message.count(str(tmp_path / "nope.zip")) == 1
