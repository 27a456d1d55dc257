"""regrow core: Algorithm 1 of "Region Growing Curriculum Generation for
Reinforcement Learning" (Molchanov et al., 2018) with a TRPO learner.

Pure library code: no HTTP, no database. ``regrow.server`` and ``regrow.worker`` build on
it. Nothing is re-exported here, so that importing one module (``regrow.core.spec`` in the
server, say) loads only what that module needs: the server never loads torch.
"""
