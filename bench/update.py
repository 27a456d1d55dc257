"""Where one TRPO update's time goes (issue 14): the profile of ``TRPO.update_policy`` on a
real batch, part by part, beside the iteration it belongs to.

A SparseReacher run (adaptive sigma, the defaults, seed 0, one torch thread) plays
``--iteration`` - 1 iterations; the next one's batch is kept with the learner's state
before its update. That update is then repeated ``--repeats`` times from the same state,
each repeat the same arithmetic. The parts are timed by wrapping the functions the update
calls (nothing of the algorithm is copied here):

- the forward pass at theta_old (``ClosedForm.forward``: ``core/fast/mlp.py``'s pass) and the
  surrogate's gradient;
- conjugate gradient, and inside it its Fisher-vector products (``cg_iters`` of them);
- x^T F x: the one product after conjugate gradient;
- the line search: its forward passes (``policy(batch.obs)``), KLs (``mean_kl``) and
  surrogates, per try;
- the value fit (``vf_epochs`` passes of Adam).

Printed: the median of each part in ms and the median whole update; and the iteration's
wall time (the median over the iterations played) with the update's share of it.

It also runs against an older checkout installed in a venv of its own, for a profile
before and after on one machine (``docs/algorithm.md``, "The learner's cost"), e.g. issue
14's starting code::

    git worktree add /tmp/old 112e86e && python3 -m venv /tmp/old-venv
    /tmp/old-venv/bin/pip install -e '/tmp/old[worker]' threadpoolctl
    /tmp/old-venv/bin/python bench/update.py      # from this checkout: its bench, their code

    python bench/update.py [--iteration 9] [--repeats 30] [--set trpo.fvp_stride=1]
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import time
from collections import defaultdict
from collections.abc import Callable

from regrow.core import records as M
from regrow.core import trpo as reference
from regrow.core.config import TrainConfig, Variant
from regrow.core.fast import trpo
from regrow.core.loop import Trainer

try:
    from regrow.core.fast.threads import use_one_thread
except ImportError:     # a checkout from before core/fast/threads.py (issue 14's "before")
    def use_one_thread() -> None:
        import torch
        from threadpoolctl import threadpool_limits
        torch.set_num_threads(1)
        threadpool_limits(1)

PARTS = (M.TIME_SAMPLING, M.TIME_ROLLOUTS, M.TIME_UPDATE, M.TIME_EVAL)


class Timers:
    """Seconds and calls per name, for one repeat at a time."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.depth = 0
        """How many timed calls are running: ``outermost`` wrappers count only at 0."""

    def wrap(self, name: str, f: Callable, outermost: bool = False) -> Callable:
        """f, its time added to ``name``; with ``outermost`` only where no other timed call
        encloses it (a call an older checkout makes inside one already timed)."""
        def timed(*args, **kwargs):
            if outermost and self.depth:
                return f(*args, **kwargs)
            self.depth += 1
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                self.depth -= 1
                self.seconds[name] += time.perf_counter() - t0
                self.calls[name] += 1
        return timed


def instrument(timers: Timers, learner: trpo.FastTRPO) -> None:
    """Wrap what ``update_policy`` calls: module functions where ``_policy_step`` looks
    them up, the learner's own methods on the instance. A name an older checkout lacks
    (``surrogate_gradient`` came with issue 14, ``ClosedForm`` with issue 41) is left out:
    its time falls in "the rest"."""
    if hasattr(trpo, "ClosedForm"):
        trpo.ClosedForm.forward = timers.wrap(  # type: ignore[method-assign]
            "forward at theta_old", trpo.ClosedForm.forward)
    if hasattr(trpo, "surrogate_gradient"):
        trpo.surrogate_gradient = timers.wrap("surrogate gradient", trpo.surrogate_gradient)
    # The step itself: ``trpo_step`` in core/trpo.py since issue 41 (it looks up conjugate
    # gradient, the KL and the surrogate there); the learner's own methods before it.
    step = reference if hasattr(reference, "trpo_step") else None
    owner = step if step is not None else trpo
    owner.conjugate_gradient = timers.wrap(  # type: ignore[attr-defined]
        "conjugate gradient", owner.conjugate_gradient)  # type: ignore[attr-defined]
    make_fvp = trpo.fisher_vector_product

    def fisher_vector_product(*args, **kwargs):
        return timers.wrap("Fisher-vector products", make_fvp(*args, **kwargs))

    trpo.fisher_vector_product = fisher_vector_product  # type: ignore[assignment]
    if step is not None:
        step.mean_kl = timers.wrap("line search: forward + KL", step.mean_kl)  # type: ignore[assignment]
        step.surrogate = timers.wrap("line search: surrogate", step.surrogate)  # type: ignore[assignment]
    else:
        learner.mean_kl = timers.wrap(  # type: ignore[attr-defined]
            "line search: forward + KL", learner.mean_kl)  # type: ignore[attr-defined]
        learner.surrogate = timers.wrap(  # type: ignore[attr-defined]
            "line search: surrogate", learner.surrogate)  # type: ignore[attr-defined]
    # The line search's forward pass at each try, ``policy(batch.obs)`` (inside ``mean_kl``
    # before issue 41, where the outermost rule leaves it to that timer).
    learner.policy.forward = timers.wrap(  # type: ignore[method-assign]
        "line search: forward", learner.policy.forward, outermost=True)
    learner._fit_value = timers.wrap("value fit", learner._fit_value)  # type: ignore[method-assign]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iteration", type=int, default=9,
                        help="the iteration whose batch is profiled")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                        help="override a config field, e.g. trpo.fvp_stride=1")
    args = parser.parse_args()
    use_one_thread()
    cfg = TrainConfig(env="SparseReacher", iterations=args.iteration,
                      variant=Variant.adaptive_sigma())
    if args.set:
        from compare import arm_config
        cfg = arm_config(cfg.to_dict(), [(k, json.loads(v)) for k, v in
                                         (s.split("=", 1) for s in args.set)])
    trainer = Trainer(cfg, seed=0)
    learner = trainer.learner
    assert isinstance(learner, trpo.FastTRPO)
    kept: list[tuple[trpo.Batch, dict]] = []
    update = learner.update_policy

    def keep(batch: trpo.Batch) -> dict[str, float]:
        kept[:] = [(batch, copy.deepcopy(learner.state_dict()))]
        return update(batch)

    learner.update_policy = keep  # type: ignore[method-assign]
    iteration_seconds = []
    for _ in range(args.iteration):
        m = trainer.step().metrics
        iteration_seconds.append(sum(m[k] for k in PARTS))
    learner.update_policy = update  # type: ignore[method-assign]
    batch, state = kept[0]

    timers = Timers()
    instrument(timers, learner)
    per_part: dict[str, list[float]] = defaultdict(list)
    totals = []
    for _ in range(args.repeats):
        learner.load_state_dict(copy.deepcopy(state))
        timers.seconds.clear()
        timers.calls.clear()
        t0 = time.perf_counter()
        update(batch)
        totals.append(time.perf_counter() - t0)
        for name, s in timers.seconds.items():
            per_part[name].append(s)
        calls = dict(timers.calls)
    getattr(trainer, "close", lambda: None)()   # older checkouts have no close

    def ms(name: str) -> float:
        return 1e3 * statistics.median(per_part[name]) if name in per_part else 0.0

    total = 1e3 * statistics.median(totals)
    inside_cg = calls["Fisher-vector products"] - 1     # the last one is x^T F x
    product = ms("Fisher-vector products") / calls["Fisher-vector products"]
    tries = calls["line search: forward + KL"]
    rows = [(name, ms(part)) for name, part in (
        ("forward pass at theta_old", "forward at theta_old"),
        ("surrogate and its gradient", "surrogate gradient")) if part in per_part]
    rows += [
            (f"conjugate gradient: {inside_cg} products of {product:.2f} ms + vectors",
             ms("conjugate gradient")),
            ("x^T F x: one product", product),
            (f"line search: {tries} tr{'y' if tries == 1 else 'ies'}",
             ms("line search: forward") + ms("line search: forward + KL")
             + ms("line search: surrogate")),
            ("value fit", ms("value fit"))]
    rows.append(("the rest (normalising A, parameter copies)", total - sum(v for _, v in rows)))
    print(f"TRPO update on SparseReacher, iteration {args.iteration} of seed 0: "
          f"{len(batch.obs):,} samples, median of {args.repeats} repeats from the same state")
    for name, value in rows:
        print(f"  {name:52s} {value:6.2f} ms  {100 * value / total:4.1f}%")
    print(f"  {'the whole update':52s} {total:6.2f} ms")
    it = 1e3 * statistics.median(iteration_seconds[1:])
    print(f"an iteration of the same run (median of iterations 2-{args.iteration}): "
          f"{it:.1f} ms; the update is {100 * total / it:.1f}% of it")


if __name__ == "__main__":
    main()
