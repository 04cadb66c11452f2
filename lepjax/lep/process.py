"""The LEP as an exploration process (``lepjax.exploration`` interface; paper Sec. II-C, SPEC.md section 5).

  eps_t ~ p_LEP(a | s_{t_r:t}),   t_r = t - (t mod h):

``sample(key, state, obs, t, params)`` zeroes the LSTM carry when ``t % h == 0`` *before* reading
``obs`` (so at t_r the LSTM has seen s_{t_r} only), steps the LSTM on ``obs``, and draws
eps = scale * (mu + sigma * N(0, I)). ``reset`` (episode start) zeroes the carry too; with DDPG's t = 0
after a reset the two coincide. ``scale`` defaults to 1: the paper adds raw LEP samples to the actor.

params (``LEPNoiseParams``): ``model`` = the LEP params pytree (``lepjax.lep.model``; arrays, so lanes
can be vmapped / stacked with ``stack_params``), ``scale`` () or (action_size,) and ``period`` () int32,
the reset period h (default the process' ``h``). Since h is a per-lane value, LEPs trained on windows
of different h (same sizes) run as lanes of one program, each with its own model and h. state
(``LEPNoiseState``): the LSTM carry (h, c).

Observations: the LEP normalises its input with the mean/std of *its* training data, so ``obs`` must be
the RAW environment observation. The returned process carries ``obs_input = "raw"`` to say so; an
agent must pass raw observations to it (see the DDPG note in ``lepjax/lep/__init__``).
"""
import jax
import jax.numpy as jnp

from lepjax.exploration.base import NoiseProcess
from lepjax.exploration.params import as_param
from lepjax.lep.model import LEPConfig, check_params, sample_step, zero_carry
from lepjax.pytree import pytree_dataclass
from lepjax.validation import keyword_checked, positive_int

NAME = "lep"


class LEPNoiseProcess(NoiseProcess):
    """A ``NoiseProcess`` (same six fields) that also says which observation it needs: ``obs_input``
    is "raw" (the environment's observation, not an agent's normalised one)."""

    __slots__ = ()
    obs_input = "raw"


@pytree_dataclass
class LEPNoiseParams:
    """model: LEP params (``lepjax.lep.model.init_model`` structure); scale: () or (act,) float32 >= 0;
    period: () int32 >= 1, steps between LSTM resets (h)."""

    model: dict
    scale: jax.Array
    period: jax.Array


@pytree_dataclass
class LEPNoiseState:
    """The LSTM carry: h, c, each (hidden,) float32."""

    h: jax.Array
    c: jax.Array


def make_lep_noise(model_config: LEPConfig, h: int = None) -> LEPNoiseProcess:
    """The LEP exploration process for ``model_config`` (sizes, hidden, log-std range). ``h``: the reset
    period, default ``model_config.h`` (the window length the model was trained on, as in the paper)."""
    if not isinstance(model_config, LEPConfig):
        raise ValueError(f"make_lep_noise: model_config must be an LEPConfig, got {type(model_config).__name__}")
    config = model_config
    period_default = positive_int("make_lep_noise", "h", config.h if h is None else h)
    act, obs_size = config.act_size, config.obs_size

    def make_params(model=None, scale=1.0, period=None) -> LEPNoiseParams:
        if model is None:
            raise ValueError("lep: make_params needs model= (LEP params, e.g. load_lep(path).params or train_lep's)")
        if hasattr(model, "params") and hasattr(model, "config"):  # an LEPModel
            if model.config.obs_size != obs_size or model.config.act_size != act:
                raise ValueError(f"lep: the model's config {model.config} does not match the process' {config}")
            model = model.params
        check_params(model, config)
        scale = as_param("lep scale", scale, low=0.0)
        if jnp.shape(scale) not in ((), (act,)):
            raise ValueError(f"lep: scale must have shape () or ({act},), got {jnp.shape(scale)}")
        period_v = period_default if period is None else positive_int("lep", "period", period)
        return LEPNoiseParams(model=jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), model), scale=scale,
                              period=jnp.asarray(period_v, jnp.int32))

    def _zero():
        hh, cc = zero_carry(config)
        return LEPNoiseState(hh, cc)

    def init(key, params: LEPNoiseParams) -> LEPNoiseState:
        check_params(params.model, config)
        return _zero()

    def reset(key, state: LEPNoiseState, params: LEPNoiseParams) -> LEPNoiseState:
        return _zero()

    def sample(key, state: LEPNoiseState, obs, t, params: LEPNoiseParams):
        if jnp.shape(obs) != (obs_size,):
            raise ValueError(
                f"lep: obs must have shape ({obs_size},) (the LEP's observation size, one step), got {jnp.shape(obs)}"
            )
        fresh = (jnp.asarray(t) % params.period) == 0
        carry = jax.tree.map(lambda x: jnp.where(fresh, jnp.zeros_like(x), x), (state.h, state.c))
        eps, (hh, cc) = sample_step(config, params.model, carry, obs, key)
        return params.scale * eps, LEPNoiseState(hh, cc)

    return LEPNoiseProcess(NAME, act, keyword_checked(NAME, make_params), init, reset, sample)


__all__ = ["LEPNoiseProcess", "LEPNoiseParams", "LEPNoiseState", "make_lep_noise", "NAME"]
