"""LAPACK-backed linear algebra that stays safe under ``vmap`` on XLA:CPU.

On the CPU, jaxlib runs a batched LAPACK call (``jnp.linalg.qr``, ``svd``/``pinv``, ...) as one thunk
on XLA's intra-op thread pool that fans its batch out into that same pool and blocks until the
pieces are done (``jax::ParallelBatchMap``). When as many such calls run at once as the pool has
threads (2 on a 2-core machine: e.g. the independent orthogonal initialisers of PPO's two
networks under ``vmap`` over lanes), every worker waits for pieces that no worker is left to run,
and the process hangs for good. Seen here: the CI suite stopped in ``test_ppo_learns_pointmass``,
two pool threads inside ``lapack_sgeqrf_ffi`` -> ``ParallelBatchMap`` -> ``BlockingCounter::Wait``,
every other XLA thread idle (gdb, jaxlib 0.10.2; the same re-entrant-pool wedge as the FFT one
described in PyAutoLabs/PyAutoFit#1530).

``one_at_a_time(f)`` gives ``f`` a batching rule that loops over the batch (``lax.map``), so each
LAPACK call sees one matrix and never fans out. The numbers are those of the batched call (the same
LAPACK routine on each matrix), and these calls are on small matrices, off the hot path (network
initialisation, the scripted controllers' 6x7 pseudo-inverse).
"""
import jax
import jax.numpy as jnp


def one_at_a_time(f):
    """``f(*arrays)`` with a vmap rule that applies it to one batch element at a time (``lax.map``).
    Nested vmaps nest the loops. Positional array arguments only."""
    g = jax.custom_batching.custom_vmap(f)

    @g.def_vmap
    def rule(axis_size, in_batched, *args):
        full = [a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a)) for a, b in zip(args, in_batched)]
        out = jax.lax.map(lambda xs: g(*xs), tuple(full))
        return out, jax.tree.map(lambda _: True, out)

    return g


def _qr(a):
    return jnp.linalg.qr(a)


def _pinv(a):
    return jnp.linalg.pinv(a)


qr = one_at_a_time(_qr)
"""``jnp.linalg.qr`` (reduced), one matrix per LAPACK call under vmap."""
pinv = one_at_a_time(_pinv)
"""``jnp.linalg.pinv``, one matrix per LAPACK call under vmap."""

__all__ = ["one_at_a_time", "qr", "pinv"]
