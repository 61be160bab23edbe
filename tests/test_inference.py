"""What a trained model gives besides predict: its exported policy (TorchScript, ONNX) and its values (predict_value),
for every declared algorithm."""

import numpy as np
import pytest
import torch as th
from algorithms import small
from gymnasium import spaces

from sb3_offline import IQL, TD3BC
from sb3_offline.common.torch_layers import NormalizedFlattenExtractor
from sb3_offline.datasets import load_offline_data
from sb3_offline.discrete import DiscreteCQL
from sb3_offline.ope import estimate
from sb3_offline.registry import DECLARATIONS

# (label, class, small settings, action kind): every declared algorithm and variant, BC once per action kind
CASES = [
    (f"{a.name}{'-' + next(iter(a.variants[k - 1])) if k else ''}-{kind}", a, small(settings), kind)
    for a in DECLARATIONS.values()
    for k, settings in enumerate(a.test_settings())
    for kind in ("box", "discrete")
    if getattr(a, kind)
]


def _trained(declaration, settings, kind, request):
    th.set_num_threads(1)
    dataset = request.getfixturevalue("pendulum_small" if kind == "box" else "cartpole_random")
    # with the dataset's normalization (off by default where a reference does not normalize: ReBRAC)
    model = declaration.load()("MlpPolicy", None, dataset=dataset.id, offline_steps=5, seed=0,
                               **{"normalize_observations": True, **settings})  # fmt: skip
    return model.learn()


def _extractor(model) -> NormalizedFlattenExtractor:
    return next(m for m in model.policy.modules() if isinstance(m, NormalizedFlattenExtractor))


def _observations(model, n: int = 100) -> np.ndarray:
    """Observations spread beyond the dataset's (its normalization matters) and float32, as an env gives them."""
    rng = np.random.default_rng(0)
    mean = _extractor(model).obs_mean.cpu().numpy() if model.normalize_observations else 0.0
    return (mean + 2.0 * rng.standard_normal((n, *model.observation_space.shape))).astype(np.float32)


def _check_actions(got: np.ndarray, want: np.ndarray, kind: str) -> None:
    assert got.shape == want.shape
    if kind == "discrete":
        np.testing.assert_array_equal(got, want)
    else:
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("label,declaration,settings,kind", CASES, ids=[c[0] for c in CASES])
def test_the_torchscript_file_acts_as_predict(label, declaration, settings, kind, request, tmp_path):
    model = _trained(declaration, settings, kind, request)
    assert model.normalize_observations  # the statistics are in the file too: observations below are raw
    obs = _observations(model)
    path = model.export(tmp_path / "policy")
    assert path == tmp_path / "policy.pt"
    policy = th.jit.load(str(path))  # plain torch: no class of this package is needed to run it
    with th.no_grad():
        batch, one = policy(th.as_tensor(obs)).numpy(), policy(th.as_tensor(obs[0])).numpy()
    want = model.predict(obs, deterministic=True)[0]
    _check_actions(batch, want, kind)
    _check_actions(one, model.predict(obs[0], deterministic=True)[0], kind)


@pytest.mark.parametrize("label,declaration,settings,kind", CASES, ids=[c[0] for c in CASES])
def test_the_onnx_file_acts_as_predict(label, declaration, settings, kind, request, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    model = _trained(declaration, settings, kind, request)
    obs = _observations(model)
    path = model.export(tmp_path / "policy", format="onnx")
    assert path == tmp_path / "policy.onnx"
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (actions,) = session.run(None, {"observation": obs})
    _check_actions(actions, model.predict(obs, deterministic=True)[0], kind)


def test_export_leaves_the_model_as_it_was_and_refuses_unknown_formats(pendulum_small, tmp_path):
    model = TD3BC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=0, policy_kwargs={"net_arch": [8]})
    model.policy.set_training_mode(True)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.export(tmp_path / "a.pt")
    model.export(tmp_path / "a.pt")  # replaced whole (written beside it, then moved), no temporary file left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.pt"]
    assert model.policy.training and all(p.requires_grad for p in model.policy.actor.parameters())
    assert all(th.equal(v, model.policy.state_dict()[k]) for k, v in before.items())
    with pytest.raises(ValueError, match="export writes 'torchscript' or 'onnx'"):
        model.export(tmp_path / "a.tf", format="tflite")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        model.export(tmp_path, format="torchscript")


# --- predict_value ---
def _normalized(model, obs: np.ndarray) -> th.Tensor:
    extractor = _extractor(model)
    return (th.as_tensor(obs) - extractor.obs_mean) / extractor.obs_std


def test_continuous_values_are_the_networks_by_hand(pendulum_small):
    th.set_num_threads(1)
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=20, batch_size=32, seed=1,
                policy_kwargs={"net_arch": [16]}).learn()  # fmt: skip
    obs = _observations(model, 7)
    actions = np.random.default_rng(1).uniform(-2.0, 2.0, (7, 1)).astype(np.float32)  # Pendulum's units
    policy, x = model.policy, _normalized(model, obs)
    with th.no_grad():
        q_members = policy.critic.q_net(th.cat([x, th.as_tensor(actions) / 2.0], dim=1))  # scaled to [-1, 1]
        np.testing.assert_allclose(model.predict_value(obs, actions), q_members.min(0).values.reshape(-1), rtol=1e-5)
        np.testing.assert_allclose(model.predict_value(obs), policy.value_net(x).reshape(-1), rtol=1e-5)  # IQL's V
        assert model.predict_value(obs[0], actions[0]) == pytest.approx(float(q_members.min(0).values[0, 0]), rel=1e-5)
    # Without a V network: Q at the deterministic action, the minimum over the ensemble.
    td3bc = TD3BC("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=0, policy_kwargs={"net_arch": [16]})
    x = _normalized(td3bc, obs)
    with th.no_grad():
        pi = td3bc.policy.actor.mu(x)
        q = td3bc.policy.critic.q_net(th.cat([x, pi], dim=1)).min(0).values.reshape(-1)
    np.testing.assert_allclose(td3bc.predict_value(obs), q, rtol=1e-5)
    np.testing.assert_allclose(td3bc.predict_value(obs, td3bc.predict(obs, deterministic=True)[0]), q, rtol=1e-4)


def test_discrete_values_are_the_networks_by_hand(cartpole_random):
    model = DiscreteCQL("MlpPolicy", None, dataset=cartpole_random.id, offline_steps=0, policy_kwargs={"net_arch": [16]})
    obs = _observations(model, 6)
    with th.no_grad():
        q = model.policy.q_net.q_net(_normalized(model, obs)).numpy()
    np.testing.assert_allclose(model.predict_value(obs), q, rtol=1e-5)
    actions = np.array([0, 1, 1, 0, 1, 0])
    np.testing.assert_allclose(model.predict_value(obs, actions), q[np.arange(6), actions], rtol=1e-5)
    np.testing.assert_allclose(model.predict_value(obs[2]), q[2], rtol=1e-5)
    with pytest.raises(ValueError, match=r"indices in \[0, 1\]"):
        model.predict_value(obs, np.array([0, 1, 2, 0, 1, 0]))


@pytest.mark.parametrize("label,declaration,settings,kind", CASES, ids=[c[0] for c in CASES])
def test_value_shapes(label, declaration, settings, kind, request):
    th.set_num_threads(1)
    dataset = request.getfixturevalue("pendulum_small" if kind == "box" else "cartpole_random")
    model = declaration.load()("MlpPolicy", None, dataset=dataset.id, offline_steps=0, seed=0, **settings)
    obs = _observations(model, 5)
    actions = model.predict(obs, deterministic=True)[0]
    if declaration.name == "bc":
        with pytest.raises(NotImplementedError, match="BC learns no Q or V function"):
            model.predict_value(obs)
        return
    n = model.action_space.n if isinstance(model.action_space, spaces.Discrete) else None
    assert model.predict_value(obs).shape == ((5, n) if n else (5,))
    assert model.predict_value(obs[0]).shape == ((n,) if n else ())
    assert model.predict_value(obs, actions).shape == (5,)
    assert model.predict_value(obs[0], actions[0]).shape == ()
    assert model.predict_value(obs).dtype == np.float32
    with pytest.raises(ValueError, match="give one action of shape"):
        model.predict_value(obs, actions[:3])


def test_the_offline_estimators_score_with_the_same_values(pendulum_small):
    model = IQL("MlpPolicy", None, dataset=pendulum_small.id, offline_steps=0, policy_kwargs={"net_arch": [16]})
    data = load_offline_data(pendulum_small.id)
    env_actions = model.policy.unscale_action(data.actions)  # the dataset's actions, in [-1, 1], in env units
    by_hand = float(np.mean(model.predict_value(data.observations, env_actions).astype(np.float64)))
    assert estimate(model, data, ["dataset_q"])["dataset_q"] == pytest.approx(by_hand, rel=1e-4)
