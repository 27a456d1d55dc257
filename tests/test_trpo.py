"""TRPO's numerical parts: CG, the Fisher-vector product, the constrained step."""

import numpy as np
import pytest
import torch
from torch.nn.utils import parameters_to_vector

from regrow.core import trpo as reference
from regrow.core.config import TRPOConfig, ValueConfig
from regrow.core.fast import tanh as tanh_module
from regrow.core.fast.mlp import Mlp
from regrow.core.fast.tanh import tanh_
from regrow.core.fast.trpo import (
    FastTRPO,
    fisher_vector_product,
    surrogate_gradient,
)
from regrow.core.learner import Batch, conjugate_gradient, fisher_rows
from regrow.core.learners import make_learner
from regrow.core.policy import (
    GaussianPolicy,
    Tanh,
    ValueFunction,
    gaussian_kl,
)

BOTH = pytest.mark.parametrize("learner_class", [FastTRPO, reference.TRPO],
                               ids=["fast", "reference"])
VALUE = ValueConfig()


def TRPO(policy, value, cfg, generator, **kw):
    """The default learner (the fast TRPO) with the default value fit."""
    return FastTRPO(policy, value, cfg, VALUE, generator, **kw)


def test_conjugate_gradient_matches_a_direct_solve():
    g = np.random.default_rng(0)
    M = g.normal(size=(12, 12))
    A = M @ M.T + 0.5 * np.eye(12)
    b = g.normal(size=12)
    At = torch.tensor(A)
    x = conjugate_gradient(lambda v: At @ v, torch.tensor(b), iters=50)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(A, b), rtol=1e-6, atol=1e-8)


def test_conjugate_gradient_with_few_iterations_still_reduces_the_residual():
    g = np.random.default_rng(1)
    M = g.normal(size=(30, 30))
    A = torch.tensor(M @ M.T + np.eye(30))
    b = torch.tensor(g.normal(size=30))
    x = conjugate_gradient(lambda v: A @ v, b, iters=5)
    assert torch.linalg.norm(A @ x - b) < torch.linalg.norm(b)


def tiny_policy(seed=0, activation="tanh"):
    torch.manual_seed(seed)
    policy = GaussianPolicy(3, 2, (4,), init_log_std=-0.3, activation=activation).double()
    with torch.no_grad():
        policy.mean_net[-1].weight.normal_()  # not the small init: a non-trivial Jacobian
        policy.log_std.copy_(torch.tensor([-0.3, 0.2], dtype=torch.float64))
    return policy


def explicit_fisher(policy, obs):
    """F = mean_s [J_s^T diag(1/std^2) J_s] for the mean's parameters, 2 I for log std.

    The Fisher matrix of N(mu_theta(s), diag(std)^2) with state-independent log std;
    its mean/log-std cross terms vanish. Blocks are laid out in the order of
    ``policy.parameters()``, the order the flat parameter vector uses.
    """
    params = list(policy.parameters())
    sizes = [p.numel() for p in params]
    offsets = np.cumsum([0, *sizes])
    n = offsets[-1]
    k = next(i for i, p in enumerate(params) if p is policy.log_std)
    mean_params = [p for p in params if p is not policy.log_std]
    n_act = policy.log_std.numel()
    inv_var = torch.exp(-2.0 * policy.log_std.detach())
    F_mean = 0.0
    for x in obs:
        rows = []
        for i in range(n_act):
            grads = torch.autograd.grad(policy.mean_net(x)[i], mean_params)
            rows.append(torch.cat([g.reshape(-1) for g in grads]))
        J = torch.stack(rows)
        F_mean = F_mean + J.T @ torch.diag(inv_var) @ J
    F_mean = F_mean / len(obs)
    mean_index = np.concatenate([np.arange(offsets[i], offsets[i + 1])
                                 for i in range(len(params)) if i != k])
    F = torch.zeros(n, n, dtype=torch.float64)
    F[np.ix_(mean_index, mean_index)] = F_mean
    ls = slice(offsets[k], offsets[k + 1])
    F[ls, ls] = 2.0 * torch.eye(n_act, dtype=torch.float64)
    return F


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("product", [fisher_vector_product, reference.fisher_vector_product],
                         ids=["closed form", "autograd"])
def test_fisher_vector_product_equals_the_explicit_fisher_matrix(product, activation):
    policy = tiny_policy(activation=activation)
    obs = torch.randn(6, 3, dtype=torch.float64)
    with torch.no_grad():
        mean_old = policy(obs)
        log_std_old = policy.log_std.clone()
    fvp = product(policy, obs, mean_old, log_std_old, damping=0.0)
    F = explicit_fisher(policy, obs)
    v = torch.randn(F.shape[0], dtype=torch.float64)
    np.testing.assert_allclose(fvp(v).numpy(), (F @ v).numpy(), rtol=1e-8, atol=1e-10)
    damped = product(policy, obs, mean_old, log_std_old, damping=0.1)
    np.testing.assert_allclose(damped(v).numpy(), (F @ v + 0.1 * v).numpy(), rtol=1e-8)


def fixed_batch(seed=0, n=512, activation="tanh"):
    torch.manual_seed(seed)
    policy = GaussianPolicy(4, 2, (16, 16), init_log_std=-0.5, activation=activation)
    value = ValueFunction(4, (16, 16), activation=activation)
    obs = torch.randn(n, 4)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        actions = policy.sample(obs, gen)
        logp = policy.log_prob(obs, actions)
    # Advantages that reward moving the first action dimension up where obs[0] > 0.
    adv = torch.sign(obs[:, 0]) * actions[:, 0] + 0.1 * torch.randn(n, generator=gen)
    returns = torch.randn(n, generator=gen)
    batch = Batch(obs=obs, actions=actions, log_prob=logp, advantages=adv, returns=returns)
    return policy, value, batch


def normalised(adv):
    return (adv - adv.mean()) / (adv.std(correction=0) + 1e-8)


@BOTH
def test_trpo_step_respects_the_kl_bound_and_improves_the_surrogate(learner_class):
    policy, value, batch = fixed_batch()
    cfg = TRPOConfig(max_kl=0.01)
    learner = learner_class(policy, value, cfg, VALUE, torch.Generator().manual_seed(0))
    with torch.no_grad():
        mean_old = policy(batch.obs)
        log_std_old = policy.log_std.clone()
        before = reference.surrogate(policy, batch, normalised(batch.advantages)).item()
    stats = learner.update_policy(batch)
    with torch.no_grad():
        kl = gaussian_kl(mean_old, log_std_old, policy(batch.obs), policy.log_std).mean().item()
        after = reference.surrogate(policy, batch, normalised(batch.advantages)).item()
    assert stats["trpo/ls_accepted"] == 1.0
    assert kl <= cfg.max_kl
    assert kl == pytest.approx(stats["trpo/kl"], rel=1e-4)
    # The full step's scaling to the bound: tests/test_trpo_outside.py, on a case asserted
    # not to backtrack.
    assert after > before
    assert after - before == pytest.approx(stats["trpo/surrogate_gain"], rel=1e-4)
    assert stats["value/loss"] > 0.0


@BOTH
def test_a_batch_without_log_prob_takes_it_from_the_current_policy(learner_class):
    """``Batch.log_prob`` None (the current policy collected the batch): the update is
    that of the batch carrying ``policy.log_prob``, bit for bit (both passes at theta_old
    are in torch's arithmetic, the fast one by ``Mlp.of(net, torch=True)``)."""
    results = []
    for given in (True, False):
        policy, value, batch = fixed_batch(seed=3)
        if not given:
            batch = Batch(obs=batch.obs, actions=batch.actions, log_prob=None,
                          advantages=batch.advantages, returns=batch.returns)
        learner = learner_class(policy, value, TRPOConfig(), VALUE,
                                torch.Generator().manual_seed(0))
        stats = learner.update_policy(batch)
        results.append((stats, parameters_to_vector(policy.parameters()).detach()))
    (s1, p1), (s2, p2) = results
    assert s1 == s2 and s1["trpo/ls_accepted"] == 1.0
    assert torch.equal(p1, p2)
    with pytest.raises(ValueError, match="log pi_old"):
        reference.surrogate(policy, batch, batch.advantages)


@BOTH
def test_failed_line_search_restores_the_parameters(learner_class, monkeypatch):
    policy, value, batch = fixed_batch(seed=1)
    cfg = TRPOConfig(ls_tries=4)
    learner = learner_class(policy, value, cfg, VALUE, torch.Generator().manual_seed(0))
    before = parameters_to_vector(policy.parameters()).detach().clone()
    tried = []
    kl = reference.mean_kl

    def kl_always_too_large(policy_, mean_old, log_std_old, mean):
        if torch.is_grad_enabled():     # the Fisher product's KL, not the line search's
            return kl(policy_, mean_old, log_std_old, mean)
        tried.append(parameters_to_vector(policy.parameters()).detach().clone())
        return torch.tensor(float("inf"))

    # every candidate step now violates the bound, in both learners' one line search
    monkeypatch.setattr(reference, "mean_kl", kl_always_too_large)
    stats = learner.update_policy(batch)
    assert stats["trpo/ls_accepted"] == 0.0
    assert stats["trpo/ls_backtracks"] == 4.0
    assert len(tried) == 4 and all(not torch.equal(t, before) for t in tried)
    # The candidates shrink geometrically by ls_shrink.
    steps = [torch.linalg.norm(t - before).item() for t in tried]
    assert steps[1] / steps[0] == pytest.approx(cfg.ls_shrink, rel=1e-3)
    assert torch.equal(parameters_to_vector(policy.parameters()), before)


@BOTH
def test_value_fit_reduces_the_loss(learner_class):
    policy, value, batch = fixed_batch(seed=2)
    batch.returns = batch.obs[:, 0] * 2.0 + 1.0
    learner = learner_class(policy, value, TRPOConfig(), ValueConfig(epochs=30, minibatch=64),
                            torch.Generator().manual_seed(0))
    with torch.no_grad():
        loss_before = (value(batch.obs) - batch.returns).pow(2).mean().item()
    loss_after = learner.update_policy(batch)["value/loss"]
    assert loss_after < 0.2 * loss_before


def double_mlp(seed=0, activation="tanh"):
    torch.manual_seed(seed)
    policy = GaussianPolicy(5, 3, (7, 6), init_log_std=-0.4, activation=activation).double()
    with torch.no_grad():
        policy.mean_net[-1].weight.normal_()
    return policy


def test_surrogate_gradient_equals_autograd_s():
    policy = double_mlp(seed=3)
    obs = torch.randn(40, 5, dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        actions = policy.sample(obs, gen)
        logp = policy.log_prob(obs, actions) + 0.1 * torch.randn(40, dtype=torch.float64)
    adv = torch.randn(40, dtype=torch.float64)
    batch = Batch(obs=obs, actions=actions, log_prob=logp, advantages=adv, returns=adv)
    value, grad = surrogate_gradient(Mlp.of(policy.mean_net, torch=True).forward(obs),
                                     policy.log_std.detach(), batch, adv)
    ref = reference.surrogate(policy, batch, adv)
    ref_grad = torch.autograd.grad(ref, list(policy.parameters()))
    assert value.item() == pytest.approx(ref.item(), rel=1e-12)
    np.testing.assert_allclose(grad.numpy(), torch.cat([g.reshape(-1) for g in ref_grad]).numpy(),
                               rtol=1e-10, atol=1e-12)


@pytest.mark.slow
def test_the_value_fit_in_a_process_of_its_own_changes_nothing():
    results = []
    for threads in (1, 2):
        policy, value, batch = fixed_batch(seed=4)
        learner = TRPO(policy, value, TRPOConfig(), torch.Generator().manual_seed(0),
                       threads=threads)
        stats = [learner.update_policy(batch) for _ in range(2)]
        results.append((stats, parameters_to_vector(policy.parameters()),
                        parameters_to_vector(value.parameters())))
        learner.close()
    (s1, p1, v1), (s2, p2, v2) = results
    assert s1 == s2
    assert torch.equal(p1, p2) and torch.equal(v1, v2)


@pytest.mark.slow
def test_a_failed_policy_step_still_collects_its_value_fit():
    """If the policy step fails while the value fit runs in its process, the fit's reply
    is still read: the next update gets its own, as in one thread."""
    runs = []
    for threads in (1, 2):
        policy, value, batch = fixed_batch(seed=5)
        learner = TRPO(policy, value, TRPOConfig(), torch.Generator().manual_seed(0),
                       threads=threads)
        step = learner._policy_step

        def fails(batch):
            raise RuntimeError("policy step failed")

        learner._policy_step = fails
        with pytest.raises(RuntimeError, match="policy step failed"):
            learner.update_policy(batch)
        if threads == 1:   # one thread: the fit comes after the policy step, so it did not run
            learner._fit_value(batch)
        learner._policy_step = step
        stats = learner.update_policy(batch)
        runs.append((stats, parameters_to_vector(value.parameters()).detach()))
        learner.close()
    (s1, v1), (s2, v2) = runs
    assert s1 == s2 and torch.equal(v1, v2)


def fit_and_process(seed=0):
    from regrow.core.fast.value_fit import FitProcess, ValueFit
    torch.manual_seed(seed)
    value = ValueFunction(6, (16, 16))
    optimizer = torch.optim.Adam(value.parameters(), lr=1e-2)
    fit = ValueFit(value.net, optimizer)
    return value, optimizer, fit, FitProcess(fit)


@pytest.mark.slow
def test_the_fit_process_gives_the_fit_bit_for_bit_and_ends_with_close():
    x, r = torch.randn(700, 6), torch.randn(700)
    runs = []
    for in_process in (False, True):
        value, optimizer, fit, process = fit_and_process()
        g = torch.Generator().manual_seed(3)
        if in_process:
            losses = [process.submit(x, r, epochs=2, minibatch=128, generator=g)()
                      for _ in range(3)]
        else:
            losses = [fit.fit(x, r, epochs=2, minibatch=128, generator=g) for _ in range(3)]
        state = [t for p in value.parameters()
                 for t in (optimizer.state[p]["step"], optimizer.state[p]["exp_avg"],
                           optimizer.state[p]["exp_avg_sq"])]
        runs.append((losses, parameters_to_vector(value.parameters()).detach(), state,
                     torch.randn(3, generator=g)))
        child = process.child
        process.close()
        process.close()                                   # a second close does nothing
        assert (child is None) != in_process
        if child is not None:
            assert child.process.returncode == 0          # it ended when its socket closed
    (l1, p1, s1, g1), (l2, p2, s2, g2) = runs
    assert l1 == l2 and torch.equal(p1, p2) and torch.equal(g1, g2)
    assert all(torch.equal(a, b) for a, b in zip(s1, s2, strict=True))


@pytest.mark.slow
def test_a_fit_process_that_dies_is_a_clear_error():
    value, optimizer, fit, process = fit_and_process()
    g = torch.Generator().manual_seed(0)
    x, r = torch.randn(300, 6), torch.randn(300)
    process.submit(x, r, epochs=1, minibatch=100, generator=g)()   # it is running
    before = parameters_to_vector(value.parameters()).detach().clone()
    process.child.process.kill()
    process.child.process.wait()
    with pytest.raises(RuntimeError, match=r"value fit process .*exit code -9"):
        process.submit(x, r, epochs=1, minibatch=100, generator=g)()
    assert torch.equal(parameters_to_vector(value.parameters()), before)  # nothing half-written
    process.close()


@pytest.mark.parametrize(("dtype", "rtol"), [(torch.float32, 1e-5), (torch.float64, 1e-10)])
def test_value_fit_equals_torch_adam_on_the_autograd_loss(dtype, rtol):
    """ValueFit (NumPy, in the network's dtype) follows torch.optim.Adam on the autograd
    loss mean (V - R)^2 over the same minibatches, to rounding, and leaves Adam's state
    in Adam's format."""
    from regrow.core.fast.value_fit import ValueFit
    torch.manual_seed(0)
    nets = [ValueFunction(5, (7, 6)).to(dtype) for _ in range(2)]
    nets[1].load_state_dict(nets[0].state_dict())
    x, r = torch.randn(100, 5, dtype=dtype), torch.randn(100, dtype=dtype)
    cfg = ValueConfig(epochs=3, minibatch=32, lr=1e-2)
    reference = torch.optim.Adam(nets[0].parameters(), lr=cfg.lr)
    g = torch.Generator().manual_seed(4)
    losses = []
    for _ in range(cfg.epochs):
        perm = torch.randperm(100, generator=g)
        total = 0.0
        for start in range(0, 100, cfg.minibatch):
            idx = perm[start:start + cfg.minibatch]
            loss = (nets[0](x[idx]) - r[idx]).pow(2).mean()
            reference.zero_grad()
            loss.backward()
            reference.step()
            total += loss.item() * len(idx)
        losses.append(total / 100)
    ours = torch.optim.Adam(nets[1].parameters(), lr=cfg.lr, fused=True)
    last = ValueFit(nets[1].net, ours).fit(x, r, epochs=cfg.epochs,
                                            minibatch=cfg.minibatch,
                                            generator=torch.Generator().manual_seed(4))
    assert last == pytest.approx(losses[-1], rel=rtol)
    assert losses[-1] < losses[0]
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=rtol, atol=rtol / 10)
    want, got = reference.state_dict()["state"], ours.state_dict()["state"]
    for k, st in want.items():
        assert float(got[k]["step"]) == float(st["step"]) == 12.0
        for name in ("exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(got[k][name], st[name], rtol=rtol, atol=rtol / 100)
    # a second fit goes on from that state, as Adam would: loaded, not restarted
    ValueFit(nets[1].net, ours).fit(x, r, epochs=1, minibatch=100,
                                    generator=torch.Generator())
    assert float(ours.state_dict()["state"][0]["step"]) == 13.0


def test_passes_restricted_to_rows_are_the_passes_of_those_rows():
    """TRPO's Fisher-vector products use its full-batch pass sliced to every k-th row."""
    policy = double_mlp(seed=5)
    x = torch.randn(23, 5, dtype=torch.float64)
    sub = slice(None, None, 5)
    mlp = Mlp.of(policy.mean_net, torch=True)
    part, alone = mlp.forward(x).numpy().rows(sub), mlp.forward(x[sub]).numpy()
    np.testing.assert_allclose(part.out, alone.out, rtol=1e-12)
    log_std = policy.log_std.detach()
    v = torch.randn(sum(p.numel() for p in policy.parameters()), dtype=torch.float64)
    sliced = fisher_vector_product(policy, x[sub], torch.from_numpy(part.out), log_std, 0.1,
                                   passes=part)(v)
    own = fisher_vector_product(policy, x[sub], torch.from_numpy(alone.out), log_std, 0.1)(v)
    np.testing.assert_allclose(sliced.numpy(), own.numpy(), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("numpy_form", [True, False])
@pytest.mark.parametrize("dtype, atol", [(np.float32, 2e-7), (np.float64, 4e-16)])
def test_both_tanh_forms_are_tanh_in_place(monkeypatch, numpy_form, dtype, atol):
    """``tanh_`` is NumPy's tanh or 2 sigmoid(2x) - 1, by machine; each must be tanh."""
    monkeypatch.setitem(tanh_module.NUMPY_TANH, dtype, numpy_form)
    x = (np.random.default_rng(3).standard_normal((300, 64)) * 4).astype(dtype)
    x[0, :4] = [0.0, 1e-30, -50.0, 50.0]
    exact = np.tanh(x.astype(np.float64))
    out = tanh_(x)
    assert out is x and x.dtype == dtype
    np.testing.assert_allclose(x, exact, rtol=0, atol=atol)
    assert x[0, 0] == 0.0 and x[0, 2] == -1.0 and x[0, 3] == 1.0
    t = torch.from_numpy((np.random.default_rng(4).standard_normal((50, 8)) * 4).astype(dtype))
    np.testing.assert_allclose(Tanh()(t).numpy(), np.tanh(t.numpy().astype(np.float64)),
                               rtol=0, atol=atol)


def test_the_tanh_form_follows_numpy_s_own_dispatch_report():
    """NumPy's tanh where its loop runs AVX-512, by NumPy's report, never by a timing."""
    from numpy.lib.introspect import opt_func_info

    for dtype, loop in ((np.float32, "ff"), (np.float64, "dd")):
        target = opt_func_info(func_name="^tanh$")["tanh"][loop]["current"]
        avx512 = "AVX512" in target or "X86_V4" in target
        assert tanh_module.NUMPY_TANH[dtype] is avx512


def test_the_update_does_not_depend_on_the_caller_s_blas_threads():
    """OpenBLAS rounds some of the Fisher-vector product's shapes differently threaded;
    the update runs them at one thread whatever pool its caller left."""
    from threadpoolctl import threadpool_limits

    results = []
    for threads in (1, 2):
        _, _, batch = fixed_batch(seed=4, n=5800)
        policy = GaussianPolicy(4, 2, (64, 64), init_log_std=-0.5)
        value = ValueFunction(4, (64, 64))
        with torch.no_grad():
            batch = Batch(obs=batch.obs, actions=batch.actions,
                          log_prob=policy.log_prob(batch.obs, batch.actions),
                          advantages=batch.advantages, returns=batch.returns)
        trpo = TRPO(policy, value, TRPOConfig(), torch.Generator().manual_seed(0))
        with threadpool_limits(threads, user_api="blas"):
            trpo.update_policy(batch)
        results.append(parameters_to_vector(list(policy.parameters()) +
                                            list(value.parameters())).detach())
    assert torch.equal(results[0], results[1])


def test_fisher_rows_random_strided_and_whole():
    rng = np.random.default_rng(0)
    rows = fisher_rows(1000, TRPOConfig(fvp_stride=20), rng)
    assert isinstance(rows, np.ndarray) and len(rows) == 50        # ceil(1000 / 20)
    assert len(np.unique(rows)) == 50 and np.all(np.diff(rows) > 0)  # no repeats, sorted
    assert len(fisher_rows(1001, TRPOConfig(fvp_stride=20), rng)) == 51
    assert fisher_rows(1000, TRPOConfig(fvp_stride=20, fvp_rows="strided"), rng) == slice(
        None, None, 20)
    assert fisher_rows(1000, TRPOConfig(fvp_stride=1), rng) == slice(None)
    # The same generator state, the same rows: a run stays a function of its seed.
    a = fisher_rows(500, TRPOConfig(fvp_stride=10), np.random.default_rng(7))
    np.testing.assert_array_equal(a, fisher_rows(500, TRPOConfig(fvp_stride=10),
                                                 np.random.default_rng(7)))


def test_random_fisher_rows_are_unbiased_where_a_stride_aliases_with_the_slots():
    """A batch's row t * 100 + k is step t of environment slot k: every 20th row sees
    slots {0, 20, 40, 60, 80} only. Random rows see every slot, each row equally often."""
    n, slots = 5800, 100
    strided = np.arange(n)[fisher_rows(n, TRPOConfig(fvp_stride=20, fvp_rows="strided"),
                                       np.random.default_rng(0))]
    assert sorted(set(strided % slots)) == [0, 20, 40, 60, 80]
    rng = np.random.default_rng(1)
    counts = np.zeros(n)
    draws = 400
    for _ in range(draws):
        counts[fisher_rows(n, TRPOConfig(fvp_stride=20), rng)] += 1
    # Each row is drawn with probability 290 / 5800 = 1/20: 20 of 400 draws on average.
    assert counts.mean() == pytest.approx(draws / 20)
    per_slot = np.bincount(np.arange(n) % slots, weights=counts) / (n / slots)
    assert per_slot.min() > 0.8 * draws / 20 and per_slot.max() < 1.2 * draws / 20


def test_the_fisher_rows_generator_is_part_of_the_learner_state():
    policy = GaussianPolicy(3, 2, (8,), -0.5)
    learner = TRPO(policy, ValueFunction(3, (8,)), TRPOConfig(),
                   torch.Generator().manual_seed(0), rows_rng=np.random.default_rng(5))
    learner.rows_rng.random(3)
    state = learner.state_dict()
    other = TRPO(GaussianPolicy(3, 2, (8,), -0.5), ValueFunction(3, (8,)), TRPOConfig(),
                 torch.Generator().manual_seed(0), rows_rng=np.random.default_rng(99))
    other.load_state_dict(state)
    assert other.rows_rng.random() == learner.rows_rng.random()


@pytest.mark.parametrize(("rows", "activation"), [("random", "tanh"), ("strided", "tanh"),
                                                  ("random", "relu")])
def test_the_fast_and_the_reference_trpo_give_the_same_update(rows, activation):
    """The same batch, networks, generators and settings: the same step, statistics and
    value network, to float32 rounding, over three updates in a row."""
    runs = []
    for implementation in ("fast", "reference"):
        policy, value, batch = fixed_batch(seed=4, n=1500, activation=activation)
        cfg = TRPOConfig(implementation=implementation, fvp_stride=5, fvp_rows=rows)
        learner = make_learner(policy, value, trpo=cfg, generator=torch.Generator().manual_seed(3),
                               rows_rng=np.random.default_rng(8))
        assert isinstance(learner, FastTRPO if implementation == "fast" else reference.TRPO)
        stats = [learner.update_policy(Batch(batch.obs, batch.actions, None,
                                             batch.advantages * (1 + k), batch.returns))
                 for k in range(3)]
        runs.append((stats, parameters_to_vector(policy.parameters()).detach(),
                     parameters_to_vector(value.parameters()).detach()))
    (s_fast, p_fast, v_fast), (s_ref, p_ref, v_ref) = runs
    assert [s["trpo/ls_accepted"] for s in s_fast] == [s["trpo/ls_accepted"] for s in s_ref]
    assert [s["trpo/ls_backtracks"] for s in s_fast] == [s["trpo/ls_backtracks"] for s in s_ref]
    for a, b in zip(s_fast, s_ref, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == pytest.approx(b[k], rel=2e-3, abs=1e-6), k
    # float32 rounding, compounded over three updates (conjugate gradient amplifies it)
    torch.testing.assert_close(p_fast, p_ref, rtol=1e-3, atol=5e-5)
    torch.testing.assert_close(v_fast, v_ref, rtol=1e-3, atol=5e-5)
    before = fixed_batch(seed=4, n=1500, activation=activation)[0]
    assert not torch.allclose(p_fast, parameters_to_vector(before.parameters()).detach())


def test_a_network_only_the_reference_runs_is_refused_by_the_fast_trpo_before_an_update():
    policy, value, batch = fixed_batch(seed=5)
    policy.mean_net = torch.nn.Sequential(torch.nn.Linear(4, 16), torch.nn.ELU(),
                                          torch.nn.Linear(16, 2))
    with pytest.raises(TypeError, match="ELU"):
        FastTRPO(policy, value, TRPOConfig(), VALUE, torch.Generator().manual_seed(0))
    learner = make_learner(policy, value, trpo=TRPOConfig(implementation="reference"),
                           generator=torch.Generator().manual_seed(0))
    before = parameters_to_vector(policy.parameters()).detach().clone()
    stats = learner.update_policy(batch)
    assert stats["trpo/ls_accepted"] == 1.0
    assert not torch.equal(parameters_to_vector(policy.parameters()), before)


def test_a_checkpoint_of_the_fast_trpo_resumes_in_the_reference():
    policy, value, batch = fixed_batch(seed=6)
    fast = FastTRPO(policy, value, TRPOConfig(), VALUE, torch.Generator().manual_seed(1),
                    rows_rng=np.random.default_rng(2))
    fast.update_policy(batch)
    state = fast.state_dict()
    p2, v2, _ = fixed_batch(seed=7)
    ref = reference.TRPO(p2, v2, TRPOConfig(), VALUE, torch.Generator().manual_seed(9))
    ref.load_state_dict(state)
    a = fast.update_policy(batch)
    b = ref.update_policy(batch)
    assert a["trpo/kl"] == pytest.approx(b["trpo/kl"], rel=2e-3)
    torch.testing.assert_close(parameters_to_vector(policy.parameters()).detach(),
                               parameters_to_vector(p2.parameters()).detach(),
                               rtol=1e-3, atol=5e-5)
