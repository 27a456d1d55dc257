"""The fast path: the same algorithm as the readable modules of ``core/``, measured faster.

- ``trpo.py``: TRPO's update with closed-form Fisher-vector products and surrogate
  gradient in NumPy (``FastTRPO``; the reference, with autograd, is ``core/trpo.py``);
- ``mlp.py``: the MLP's one pass without autograd (forward, J v, J^T u), which the actor,
  the TRPO products and the value fit all use; ``passes.py``: the policy as NumPy for
  acting (``NumpyActor``); ``tanh.py``: the tanh form fastest on this CPU;
- ``value_fit.py``: the value regression with a NumPy Adam, optionally in a helper process
  (``child.py``);
- ``lanes.py``: rollout groups stepped in processes of their own; ``threads.py``: one
  BLAS thread per process; ``mj_clock.py``: MuJoCo's profiling timer made cheap.

``trpo.implementation`` chooses the learner (``core/learners.py``); "fast" is the default.
"""
