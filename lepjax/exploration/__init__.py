"""Exploration processes for DDPG behind one interface (see ``lepjax.exploration.base``).

  noise = make_noise("ou", action_size=7)
  params = noise.make_params(sigma=0.3)             # or default_params("ou", sigma=0.3)
  state = noise.init(key, params)
  state = noise.reset(key, state, params)           # every episode start
  eps, state = noise.sample(key, state, obs, t, params)
  action = jnp.clip(actor(obs) + eps, -1, 1)

Many lanes: ``params = stack_params([...])`` and ``jax.vmap`` the functions over params, state, keys.
Names: "none", "gaussian", "ou", "pink", "colored" (static ``episode_length``), "param_noise"
(see ``param_noise`` for the actor perturbation the agent applies), "gsde" (static ``feature_size``,
optional ``sde_sample_freq`` and ``feature_fn``). ``make_switch({name: process, ...})``: each lane
one of several processes (its params' ``index``), for lanes of several families in one program.
"""
import inspect

from lepjax import validation

from lepjax.exploration import colored, gaussian, gsde, ou, param_noise, params, switch
from lepjax.exploration.base import NoiseProcess, NoParams, NoState
from lepjax.exploration.none import make_no_params, make_none
from lepjax.exploration.params import DEFAULT_SIGMA, stack_params
from lepjax.exploration.colored import ColoredParams, ColoredState, make_colored, make_pink
from lepjax.exploration.gaussian import GaussianParams, make_gaussian
from lepjax.exploration.gsde import GSDEParams, GSDEState, make_gsde
from lepjax.exploration.ou import OUParams, OUState, make_ou
from lepjax.exploration.param_noise import ParamNoiseParams, ParamNoiseState, make_param_noise
from lepjax.exploration.switch import SwitchParams, make_switch

_FACTORIES = {
    "none": make_none,
    "gaussian": make_gaussian,
    "ou": make_ou,
    "pink": make_pink,
    "colored": make_colored,
    "param_noise": make_param_noise,
    "gsde": make_gsde,
}
_PARAMS = {
    "none": make_no_params,
    "gaussian": gaussian.make_params,
    "ou": ou.make_params,
    "pink": colored.make_params,
    "colored": colored.make_params,
    "param_noise": param_noise.make_params,
    "gsde": gsde.make_params,
}
NOISE_NAMES = tuple(_FACTORIES)


def _factory(name: str):
    if name not in _FACTORIES:
        raise ValueError(f"unknown exploration process {name!r}; valid names: {list(NOISE_NAMES)}")
    return _FACTORIES[name]


def make_noise(name: str, action_size: int, **static) -> NoiseProcess:
    """The process ``name`` for ``action_size``-dim actions; ``static``: its shape-fixing settings."""
    factory = _factory(name)
    valid = [p for p in inspect.signature(factory).parameters if p not in ("action_size", "name")]
    validation.known_keys(name, "static setting", static, valid)
    missing = [
        p for p, spec in inspect.signature(factory).parameters.items()
        if p in valid and spec.default is inspect.Parameter.empty and p not in static
    ]
    if missing:
        raise ValueError(f"{name}: missing static setting(s) {missing}")
    return factory(action_size, **static)


def default_params(name: str, **overrides):
    """The params pytree of process ``name`` (defaults, with ``overrides``), float32 arrays."""
    _factory(name)
    return validation.keyword_checked(name, _PARAMS[name])(**overrides)


__all__ = [
    "DEFAULT_SIGMA", "NOISE_NAMES", "NoiseProcess", "NoParams", "NoState", "make_noise", "default_params", "stack_params",
    "make_none", "make_gaussian", "make_ou", "make_colored", "make_pink", "make_param_noise", "make_gsde",
    "GaussianParams", "OUParams", "OUState", "ColoredParams", "ColoredState", "ParamNoiseParams",
    "ParamNoiseState", "GSDEParams", "GSDEState", "colored", "gaussian", "gsde", "ou", "param_noise",
    "make_switch", "SwitchParams", "switch", "params",
]
