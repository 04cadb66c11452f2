"""A Cholesky factorisation and solve written out element by element, for MJX's small dense matrices.

MJX factorises the arm's 7 x 7 mass matrix (``smooth.factor_m``), its implicit-fast integrator's
M - dt D (``forward.implicit``) and the Newton solver's Hessian (``solver._update_gradient``) with
``jax.scipy.linalg.cho_factor`` / ``cho_solve``. On a GPU each is a batched cuSOLVER potrf and two
trsm with their pointer set-up, about 11 kernels per env step and 15 % of its kernel time (BENCHMARKS.md,
"The traced profile"). Written out, the n (n + 1) / 2 entries of the factor are plain arithmetic that
XLA fuses with its neighbours. The same factor up to float rounding (tests/test_small_cholesky.py).

``KukaEnv`` traces its physics inside ``unrolled_cholesky()`` (``KukaEnv(cholesky="mjx")``: MJX's
own): on an H100 the env step alone is x1.21 faster at 5 824 envs and x1.48 at 23 296 (BENCHMARKS.md,
"The written-out Cholesky"). The swap is in the jaxpr, so it is needed only around the trace; matrices
larger than ``MAX_UNROLLED_N`` keep jax's. It is per thread (a ``ContextVar``): a program traced in
another thread at the same time (the campaign compiles ahead in threads) keeps whatever it asked for.
"""
import contextlib
import contextvars
import functools
import threading

import jax
import jax.numpy as jnp

MAX_UNROLLED_N = 16  # the unrolled factor costs n^3 / 6 traced ops: the arm's n = 7 is 57


def cholesky_upper(a: jax.Array) -> jax.Array:
    """The upper factor U (n, n) of a symmetric positive definite ``a`` (n, n), a = U^T U; zeros below
    the diagonal (as ``cho_factor(a, lower=False)``; a matrix that is not positive definite gives NaN)."""
    n = a.shape[-1]
    lower = [[None] * n for _ in range(n)]  # lower[i][j] = L[i, j], i >= j
    for j in range(n):
        d = jnp.sqrt(a[j, j] - sum((lower[j][k] ** 2 for k in range(j)), jnp.zeros_like(a[j, j])))
        lower[j][j] = d
        for i in range(j + 1, n):
            lower[i][j] = (a[i, j] - sum((lower[i][k] * lower[j][k] for k in range(j)),
                                         jnp.zeros_like(a[i, j]))) / d
    zero = jnp.zeros_like(a[0, 0])
    return jnp.stack([jnp.stack([lower[j][i] if j >= i else zero for j in range(n)]) for i in range(n)])


def cho_solve_upper(u: jax.Array, b: jax.Array) -> jax.Array:
    """x (n,) or (n, k) with U^T U x = b, ``u`` (n, n) upper: forward then back substitution."""
    n = u.shape[-1]
    y = []
    for i in range(n):  # U^T y = b
        y.append((b[i] - sum((u[k, i] * y[k] for k in range(i)), jnp.zeros_like(b[i]))) / u[i, i])
    x = [None] * n
    for i in reversed(range(n)):  # U x = y
        x[i] = (y[i] - sum((u[i, k] * x[k] for k in range(i + 1, n)), jnp.zeros_like(b[i]))) / u[i, i]
    return jnp.stack(x)


_ACTIVE = contextvars.ContextVar("lepjax_unrolled_cholesky", default=False)
_INSTALL_LOCK = threading.Lock()
_JAX_OWN = {}  # jax's cho_factor / cho_solve, once the dispatching ones are in their place


def _install_dispatch() -> None:
    """Put, once per process, ``cho_factor`` / ``cho_solve`` in ``jax.scipy.linalg`` that are jax's own
    unless ``unrolled_cholesky()`` is active in the calling thread (then the unrolled ones, for
    unbatched matrices of at most ``MAX_UNROLLED_N`` rows and MJX's upper factor)."""
    with _INSTALL_LOCK:
        if _JAX_OWN:
            return
        linalg = jax.scipy.linalg
        factor, solve = linalg.cho_factor, linalg.cho_solve

        @functools.wraps(factor)
        def cho_factor(a, *args, **kwargs):
            lower = kwargs.get("lower", args[0] if args else False)
            if not _ACTIVE.get() or lower or jnp.ndim(a) != 2 or a.shape[-1] > MAX_UNROLLED_N:
                return factor(a, *args, **kwargs)
            return cholesky_upper(a), False

        @functools.wraps(solve)
        def cho_solve(c_and_lower, b, *args, **kwargs):
            c, lower = c_and_lower
            if (not _ACTIVE.get() or lower or jnp.ndim(c) != 2 or c.shape[-1] > MAX_UNROLLED_N
                    or jnp.shape(b)[0] != c.shape[-1]):
                return solve(c_and_lower, b, *args, **kwargs)
            return cho_solve_upper(c, b)

        _JAX_OWN.update(cho_factor=factor, cho_solve=solve)
        linalg.cho_factor, linalg.cho_solve = cho_factor, cho_solve


@contextlib.contextmanager
def unrolled_cholesky():
    """While active in this thread, ``jax.scipy.linalg.cho_factor`` / ``cho_solve`` on matrices of at
    most ``MAX_UNROLLED_N`` rows are the unrolled ones (the upper factor: MJX's convention)."""
    _install_dispatch()
    token = _ACTIVE.set(True)
    try:
        yield
    finally:
        _ACTIVE.reset(token)
