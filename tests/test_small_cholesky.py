"""The unrolled Cholesky factor / solve (lepjax/envs/small_cholesky.py) against jax's, and the env's
physics, which traces it into MJX: no cuSOLVER call left, the same trajectory as MJX's own up to float
rounding."""
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax.envs import KukaEnv, make
from lepjax.envs import small_cholesky as S
from lepjax.experiments import bench


def _spd(n, seed):
    a = np.random.default_rng(seed).normal(size=(n, n))
    return jnp.asarray(a @ a.T + n * np.eye(n), jnp.float32)


def test_factor_and_solve_match_jax_and_a_matrix_that_is_not_positive_definite_gives_nan():
    a = _spd(7, 0)
    u = S.cholesky_upper(a)
    ref, lower = jax.scipy.linalg.cho_factor(a)
    assert not lower
    np.testing.assert_allclose(np.triu(u), np.triu(ref), rtol=2e-6, atol=2e-6)
    np.testing.assert_array_equal(np.tril(u, -1), 0.0)
    for b in (jnp.arange(7.0), jnp.arange(21.0).reshape(7, 3)):
        x = S.cho_solve_upper(u, b)
        np.testing.assert_allclose(x, jax.scipy.linalg.cho_solve((ref, False), b), rtol=2e-5, atol=2e-6)
        np.testing.assert_allclose(a @ x, b, rtol=1e-4, atol=1e-4)
    assert np.isnan(S.cholesky_upper(a.at[3, 3].set(-1.0))).any()


def test_the_swap_replaces_jax_only_while_active_and_keeps_large_or_lower_factors():
    def f(a, b):
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), b)

    a, b = _spd(7, 1), jnp.ones(7)
    with S.unrolled_cholesky():
        swapped = str(jax.make_jaxpr(jax.vmap(f))(a[None], b[None]))
        big = str(jax.make_jaxpr(f)(_spd(S.MAX_UNROLLED_N + 1, 2), jnp.ones(S.MAX_UNROLLED_N + 1)))
        lower = str(jax.make_jaxpr(lambda a: jax.scipy.linalg.cho_factor(a, lower=True)[0])(a))
    plain = str(jax.make_jaxpr(f)(a, b))
    assert "cholesky" not in swapped and "triangular_solve" not in swapped
    assert "cholesky" in big and "cholesky" in lower and "cholesky" in plain and "triangular_solve" in plain


def test_the_swap_is_per_thread():
    """A program traced in another thread while one thread is inside ``unrolled_cholesky()`` (the
    campaign compiles ahead in threads) keeps jax's factor, and the reverse (two functions: jax caches
    a trace by function and shapes, not by the swap)."""
    def factor(a):
        return jax.scipy.linalg.cho_factor(a)[0]

    def factor_too(a):
        return jax.scipy.linalg.cho_factor(a)[0]

    a = _spd(7, 3)
    inside, traced, jaxprs = threading.Event(), threading.Event(), {}

    def hold_the_swap():
        with S.unrolled_cholesky():
            inside.set()
            traced.wait(30)
            jaxprs["held"] = str(jax.make_jaxpr(factor)(a))

    t = threading.Thread(target=hold_the_swap)
    t.start()
    inside.wait(30)
    jaxprs["other"] = str(jax.make_jaxpr(factor_too)(a))
    traced.set()
    t.join(30)
    assert "cholesky" in jaxprs["other"] and "cholesky" not in jaxprs["held"]


def test_the_force_env_pressing_on_the_table_steps_as_with_mjx_cholesky_and_calls_no_factorisation():
    """From a pose with the tip on the table (contacts in the Newton solver's Hessian), 30 control
    steps pressing down with some noise: the shipped env traces no MJX Cholesky (mass matrix,
    implicit-fast integrator, Newton Hessian), ``cholesky="mjx"`` all of them, and joint positions and
    contact force agree."""
    env, env_mjx = make("force"), KukaEnv("force", cholesky="mjx")
    assert repr(env_mjx) == "KukaEnv('force', cholesky='mjx')"
    with pytest.raises(ValueError, match="unknown cholesky='lapack'; expected one of"):
        KukaEnv("force", cholesky="lapack")
    states, params = bench.init_states(env, 2, "contact")
    push = jnp.zeros(7).at[1].set(0.1)  # the shoulder's torque presses the tip down (about 5 N)
    actions = push + 0.03 * jax.random.uniform(jax.random.PRNGKey(3), (30, 2, 7), minval=-1, maxval=1)

    def make_rollout(env):
        def rollout(s):
            def body(s, a):
                _, s, _, _, _ = jax.vmap(env.step, in_axes=(None, 0, 0, 0))(None, s, a, params)
                return s, (s.data.qpos, s.force)
            return jax.lax.scan(body, s, actions)[1]
        return rollout

    jaxpr_mjx, jaxpr = (str(jax.make_jaxpr(make_rollout(e))(states)) for e in (env_mjx, env))  # MJX's first
    assert "cholesky" not in jaxpr and "triangular_solve" not in jaxpr
    assert "cholesky" in jaxpr_mjx and "triangular_solve" in jaxpr_mjx
    q_swapped, f_swapped = jax.jit(make_rollout(env))(states)
    q, f = jax.jit(make_rollout(env_mjx))(states)
    assert float(jnp.abs(f[..., 2]).min()) > 1.0, "the tip should stay pressed on the table"
    np.testing.assert_allclose(q_swapped, q, atol=1e-6)  # 5e-10 rad seen on this CPU
    np.testing.assert_allclose(f_swapped, f, atol=1e-2)  # 2e-6 N here, 1.2e-3 N in a clean-clone CI: stiff contact
