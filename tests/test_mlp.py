"""The one MLP pass of the fast paths (core/fast/mlp.py) against autograd: the forward, J v
and J^T u, for tanh and ReLU and two widths, in float64 and float32; what it refuses; and
that the actor, the Fisher product and the value fit all compute through it."""

import numpy as np
import pytest
import torch

from regrow.core.fast import mlp as mlp_module
from regrow.core.fast.mlp import Mlp, mlp_layers
from regrow.core.policy import GaussianPolicy, ValueFunction

CASES = [(activation, hidden) for activation in ("tanh", "relu") for hidden in ((7, 6), (32,))]
TOLERANCES = {torch.float64: (1e-10, 1e-12), torch.float32: (2e-5, 2e-6)}


def network(activation, hidden, dtype, seed=0):
    torch.manual_seed(seed)
    policy = GaussianPolicy(5, 3, hidden, init_log_std=-0.4, activation=activation).to(dtype)
    with torch.no_grad():
        policy.mean_net[-1].weight.normal_()       # not the tiny start: every path matters
    return policy.mean_net


@pytest.mark.parametrize("in_torch", [False, True], ids=["numpy", "torch"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32], ids=["float64", "float32"])
@pytest.mark.parametrize("activation, hidden", CASES)
def test_the_pass_is_autograd_s_forward_jvp_and_vjp(activation, hidden, dtype, in_torch):
    """Both arithmetics (NumPy's, and torch's for TRPO's pass at theta_old)."""
    net = network(activation, hidden, dtype)
    rtol, atol = TOLERANCES[dtype]
    x = torch.randn(11, 5, dtype=dtype)
    params = list(net.parameters())
    mlp = Mlp.of(net, torch=in_torch)
    p = mlp.forward(x if in_torch else x.numpy())
    as_np = (lambda a: a.numpy()) if in_torch else (lambda a: a)  # noqa: E731
    np.testing.assert_allclose(as_np(p.out), net(x).detach().numpy(), rtol=rtol, atol=atol)
    np.testing.assert_allclose(as_np(mlp(x if in_torch else x.numpy())), as_np(p.out),
                               rtol=0, atol=0)
    # J^T u against backward
    u = torch.randn(11, 3, dtype=dtype)
    for mine, ref in zip(p.vjp(u if in_torch else u.numpy()),
                         torch.autograd.grad((net(x) * u).sum(), params), strict=True):
        np.testing.assert_allclose(as_np(mine), ref.numpy(), rtol=rtol, atol=atol)
    p = p.numpy()   # J v runs in NumPy (the Fisher product), on views of a torch pass
    # J v against autograd's: the derivative of (J^T w) . v in w, by double backward
    tangent = [torch.randn_like(q) for q in params]
    out = net(x)
    w = torch.zeros_like(out, requires_grad=True)
    jtw = torch.autograd.grad(out, params, grad_outputs=w, create_graph=True)
    ref = torch.autograd.grad(sum((g * t).sum() for g, t in zip(jtw, tangent, strict=True)),
                              w)[0]
    np.testing.assert_allclose(p.jvp([t.numpy() for t in tangent]), ref.detach().numpy(),
                               rtol=rtol, atol=atol)


@pytest.mark.parametrize("net", [
    torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.ELU(), torch.nn.Linear(2, 2)),
    torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.ReLU()),              # one after last
    torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)),        # none between
    torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Tanh(), torch.nn.Linear(2, 2)),
], ids=["ELU", "trailing ReLU", "no nonlinearity", "torch's own Tanh"])
def test_the_pass_refuses_a_network_it_does_not_mirror(net):
    with pytest.raises(TypeError, match="mirror"):
        Mlp.of(net)


def test_a_pass_on_rows_is_the_pass_of_those_rows_and_vjp_writes_where_told():
    net = network("tanh", (7, 6), torch.float64, seed=5)
    x = torch.randn(23, 5, dtype=torch.float64).numpy()
    mlp = Mlp.of(net)
    sub = np.array([0, 4, 9, 22])
    part, alone = mlp.forward(x).rows(sub), mlp.forward(x[sub])
    np.testing.assert_array_equal(part.out, alone.out)
    u = np.random.default_rng(0).normal(size=(4, 3))
    out = [np.empty(q.shape) for q in net.parameters()]
    written = part.vjp(u, out=out)
    assert all(a is b for a, b in zip(written, out, strict=True))
    for a, b in zip(out, alone.vjp(u), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13)


def test_the_float64_copy_is_a_copy_and_the_view_follows_the_module():
    net = network("relu", (32,), torch.float32)
    copy, view = Mlp.of(net, np.float64), Mlp.of(net)
    assert copy.weights[0].dtype == np.float64 and view.weights[0].dtype == np.float32
    assert copy.weights[0].T.flags["C_CONTIGUOUS"]      # h W^T reads a contiguous (in, out)
    with torch.no_grad():
        net[0].weight.add_(1.0)
    assert view.weights[0][0, 0] == net[0].weight[0, 0].item()
    assert copy.weights[0][0, 0] != pytest.approx(net[0].weight[0, 0].item())


def test_the_torch_pass_is_the_module_s_own_arithmetic_to_the_bit():
    """TRPO's pass at theta_old in torch's arithmetic: the module's forward, bit for bit (so
    the batch's log pi_old and the line search's see the same numbers)."""
    net = network("tanh", (64, 64), torch.float32)
    x = torch.randn(300, 5)
    with torch.no_grad():
        assert torch.equal(Mlp.of(net, torch=True).forward(x).out, net(x))


def test_every_fast_path_computes_through_the_one_pass(monkeypatch):
    """The actor, the fast TRPO's products and the value fit call ``Mlp``; no copy of the
    network's arithmetic is left beside it (the modules hold no forward of their own)."""
    import inspect

    from regrow.core.fast import passes, trpo, value_fit
    calls = []
    forward, call = Mlp.forward, Mlp.__call__
    monkeypatch.setattr(Mlp, "forward", lambda self, x: calls.append("forward") or forward(
        self, x))
    monkeypatch.setattr(Mlp, "__call__", lambda self, x: calls.append("call") or call(self, x))
    policy = GaussianPolicy(4, 2, (8,), init_log_std=-0.5)
    passes.NumpyActor(policy).mean(np.zeros((3, 4)))
    assert calls == ["call"]
    obs = torch.randn(6, 4)
    products = trpo.ClosedForm(policy)
    products.forward(obs)
    assert calls[-1] == "forward"
    value = ValueFunction(4, (8,))
    fit = value_fit.ValueFit(value.net, torch.optim.Adam(value.parameters()))
    calls.clear()
    fit.fit(obs, torch.randn(6), epochs=1, minibatch=6, generator=torch.Generator())
    assert calls == ["forward"]
    for module in (passes, trpo, value_fit):
        source = inspect.getsource(module)
        assert "@ W" not in source and "addmm" not in source, module.__name__
    assert not hasattr(mlp_module, "mlp_linears") and callable(mlp_layers)
