"""The zero process: noise-free actions (also the action noise of parameter-space noise)."""
import jax.numpy as jnp

from lepjax.exploration.base import NoiseProcess, NoParams, NoState
from lepjax.validation import keyword_checked, positive_int


def make_no_params() -> NoParams:
    """Params of the "none" process (empty)."""
    return NoParams()


def make_none(action_size: int) -> NoiseProcess:
    """The zero process for ``action_size``-dimensional actions."""
    action_size = positive_int(None, "action_size", action_size)

    def init(key, params):
        return NoState()

    def reset(key, state, params):
        return state

    def sample(key, state, obs, t, params):
        return jnp.zeros((action_size,), jnp.float32), state

    return NoiseProcess("none", action_size, keyword_checked("none", make_no_params), init, reset, sample)
