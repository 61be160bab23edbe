import math

import pytest
import torch as th
from torch import nn

from sb3_offline.common.losses import awr_weights, expectile_loss
from sb3_offline.common.torch_layers import EnsembleLinear, EnsembleMLP


@pytest.mark.parametrize("tau", [0.5, 0.7, 0.9])
def test_expectile_loss_brute_force(tau):
    u = th.randn(257)
    expected = sum((tau if x >= 0 else 1 - tau) * x * x for x in u.tolist()) / len(u)
    assert expectile_loss(u, tau).item() == pytest.approx(expected, rel=1e-5)


def test_awr_weights_clip_and_nonpositive_variant():
    adv = th.tensor([-1.0, 0.0, 0.5, 10.0], requires_grad=True)
    w = awr_weights(adv, beta=3.0, max_weight=100.0)
    assert not w.requires_grad
    assert w.tolist() == pytest.approx([math.exp(-3), 1.0, math.exp(1.5), 100.0])
    assert awr_weights(adv, 3.0, nonpositive=True).tolist() == pytest.approx([math.exp(-3), 1, 1, 1])


@pytest.mark.parametrize("shared_input", [True, False])
def test_ensemble_linear_equals_independent_linears(shared_input):
    th.manual_seed(0)
    n, fan_in, fan_out, batch = 3, 5, 4, 7
    layer = EnsembleLinear(n, fan_in, fan_out)
    linears = [nn.Linear(fan_in, fan_out) for _ in range(n)]
    with th.no_grad():
        for i, lin in enumerate(linears):
            lin.weight.copy_(layer.weight[i].T)
            lin.bias.copy_(layer.bias[i, 0])
    x = th.randn(batch, fan_in) if shared_input else th.randn(n, batch, fan_in)
    out = layer(x)
    ref = th.stack([lin(x if shared_input else x[i]) for i, lin in enumerate(linears)])
    th.testing.assert_close(out, ref)
    (out.square().sum()).backward()
    ref.square().sum().backward()
    for i, lin in enumerate(linears):
        th.testing.assert_close(layer.weight.grad[i], lin.weight.grad.T)
        th.testing.assert_close(layer.bias.grad[i, 0], lin.bias.grad)


def test_ensemble_init_matches_nn_linear_bounds():
    layer = EnsembleLinear(50, 256, 256)
    bound = 1 / math.sqrt(256)
    assert layer.weight.abs().max() <= bound and layer.weight.abs().max() > 0.95 * bound
    assert abs(layer.weight.std().item() - bound / math.sqrt(3)) < 1e-3  # uniform(-b, b) has std b / sqrt(3)


def test_ensemble_mlp_members_are_independent():
    mlp = EnsembleMLP(2, 3, 1, [8, 8], nn.ReLU)
    x = th.randn(4, 3)
    out = mlp(x)
    assert out.shape == (2, 4, 1)
    out[0].sum().backward()
    assert all(p.grad[1].abs().sum() == 0 for p in mlp.parameters())


def test_exact_tanh_log_density_beats_the_1e6_variant():
    """The actor's log pi(a|s) uses the exact, stable ``log(1 - tanh(z)^2)``. CORL's EDAC and the official AFU write
    ``log(1 - tanh(z)^2 + 1e-6)``, which in float32 is off by several nats once |z| passes about 5 (float32's tanh
    saturates: 1 - tanh^2 becomes 0) and biases the entropy term there; the exact form stays within float32
    rounding of the float64 truth."""
    import gymnasium as gym

    from sb3_offline.common.policies import TanhGaussianActor
    from sb3_offline.common.torch_layers import NormalizedFlattenExtractor

    space = gym.spaces.Box(-1, 1, (1,))
    extractor = NormalizedFlattenExtractor(space)
    actor = TanhGaussianActor(space, space, [], extractor, 1)
    with th.no_grad():
        actor.mu.weight.fill_(1.0), actor.mu.bias.zero_(), actor.log_std.weight.zero_()
        actor.log_std.bias.fill_(-5.0)  # a narrow Gaussian: z is close to the mean
    means = th.linspace(-12, 12, 49).view(-1, 1)
    _, log_prob = actor.action_log_prob_from_features(means, th.Generator().manual_seed(0))
    # The same z, recomputed in float64: noise from the same generator.
    noise = th.randn(means.shape, generator=th.Generator().manual_seed(0), dtype=th.float32).double()
    z = means.double() + math.exp(-5.0) * noise
    gauss = -0.5 * noise**2 - (-5.0) - 0.5 * math.log(2 * math.pi)
    truth = gauss - 2 * (math.log(2) - z - nn.functional.softplus(-2 * z))  # log(1 - tanh^2), exact in float64
    variant = (gauss.float() - th.log(1 - th.tanh(z.float()) ** 2 + 1e-6)).double()
    exact_error = (log_prob.double() - truth).abs().max().item()
    variant_error = (variant - truth).abs().max().item()
    assert exact_error < 1e-3
    assert variant_error > 5.0 and variant_error > 1000 * exact_error
