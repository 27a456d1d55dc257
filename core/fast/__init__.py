"""The fast path: the same algorithm as the readable modules of ``core/``, measured faster.

- ``trpo.py``: TRPO's update with closed-form Fisher-vector products and surrogate
  gradient in NumPy (``FastTRPO``; the reference, with autograd, is ``core/trpo.py``);
- ``passes.py``: the MLP's Jacobian products by hand, and a NumPy copy of the policy for
  acting; ``tanh.py``: the tanh form fastest on this CPU;
- ``value_fit.py``: the value regression with a NumPy Adam, optionally in a helper process
  (``child.py``);
- ``lanes.py``: rollout groups stepped in processes of their own; ``threads.py``: one
  BLAS thread per process; ``mj_clock.py``: MuJoCo's profiling timer made cheap.

``trpo.implementation`` chooses the learner (``core/learners.py``); "fast" is the default.
"""
