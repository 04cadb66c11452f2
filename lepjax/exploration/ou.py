"""Ornstein-Uhlenbeck action noise, exactly Baselines' ``OrnsteinUhlenbeckActionNoise``.

Baselines (baselines/ddpg/noise.py), Euler-Maruyama step of the OU SDE:
  x_{t+1} = x_t + theta (mu - x_t) dt + sigma sqrt(dt) N(0, I),   the sample returned is x_{t+1};
  reset sets x = 0 (``initial_noise=None``), so the first sample of an episode is one step from 0.
Stationary law of this discrete chain (rho = 1 - theta dt): mean mu, variance
sigma^2 dt / (1 - rho^2) (-> sigma^2 / (2 theta) as dt -> 0), lag-k autocorrelation rho^k.
"""
import jax
import jax.numpy as jnp

from lepjax.exploration import params as P
from lepjax.exploration.base import NoiseProcess
from lepjax.exploration.params import DEFAULT_SIGMA
from lepjax.pytree import pytree_dataclass
from lepjax.validation import check_range, keyword_checked, positive_int

# Baselines OrnsteinUhlenbeckActionNoise defaults (theta=.15, dt=1e-2); theta 0.15 is also
# Lillicrap et al. 2016, Sec. 7. dt is the noise's own time step, not the environment's.
THETA = 0.15
DT = 1e-2
FIELDS = {"sigma": (DEFAULT_SIGMA, dict(low=0.0)), "theta": (THETA, dict(low=0.0, low_open=True)),
          "dt": (DT, dict(low=0.0, low_open=True)), "mu": (0.0, {})}  # field: (default, bounds)


@pytree_dataclass
class OUParams:
    """Each () or (action_size,) float32.

    sigma: diffusion scale (>= 0), action units per sqrt(time unit); theta: mean reversion rate
    (> 0, with theta * dt < 2 for a stationary chain), 1 / time unit; dt: step (> 0), time units;
    mu: long-run mean, action units.
    """

    sigma: jax.Array
    theta: jax.Array
    dt: jax.Array
    mu: jax.Array


@pytree_dataclass
class OUState:
    """x: (action_size,) float32, the last noise value (0 after reset)."""

    x: jax.Array


def _check_stable(params: OUParams) -> None:
    name = "ou theta * dt (the chain diverges unless < 2)"
    check_range(None, name, params.theta * params.dt, high=2.0, high_open=True)


make_params, check_params = P.param_functions(OUParams, "ou", FIELDS, extra_check=_check_stable)


def stationary_variance(params: OUParams) -> jax.Array:
    """Variance of the stationary discrete chain, sigma^2 dt / (1 - (1 - theta dt)^2), action units^2."""
    rho = 1.0 - params.theta * params.dt
    return params.sigma**2 * params.dt / (1.0 - rho**2)


def make_ou(action_size: int) -> NoiseProcess:
    """The OU process for ``action_size``-dimensional actions."""
    action_size = positive_int(None, "action_size", action_size)

    def init(key, params: OUParams) -> OUState:
        check_params(params, action_size)
        return OUState(x=jnp.zeros((action_size,), jnp.float32))

    def reset(key, state: OUState, params: OUParams) -> OUState:
        return OUState(x=jnp.zeros_like(state.x))

    def sample(key, state: OUState, obs, t, params: OUParams):
        eps = jax.random.normal(key, (action_size,), jnp.float32)
        drift = params.theta * (params.mu - state.x) * params.dt
        x = state.x + drift + params.sigma * jnp.sqrt(params.dt) * eps
        return x, OUState(x=x)

    return NoiseProcess("ou", action_size, keyword_checked("ou", make_params), init, reset, sample)
