"""Adaptive parameter-space noise (Plappert et al. 2018, "Parameter Space Noise for Exploration").

Baselines' ``AdaptiveParamNoiseSpec`` (baselines/ddpg/noise.py) and its use in baselines/ddpg/ddpg.py.
As a :class:`NoiseProcess` its action noise is zero: exploration comes from acting with a perturbed
copy of the actor. The agent, holding ``state`` (the current parameter stddev), does what Baselines does:

  * at every ``agent.reset()``: ``perturbed = perturb_params(key, actor_params, state.stddev)``, then
    act with ``perturbed`` (``reset`` leaves the stddev unchanged); Baselines resets the agent at each
    episode start with one env and at each cycle start (before its rollout steps) with several;
  * before every ``ADAPTATION_INTERVAL``-th training step of a cycle (t_train = 0, 50, ...): perturb
    a separate copy with the current stddev,
    ``d = action_distance(actor(batch_obs), adaptive_actor(batch_obs))`` on a replay batch, then
    ``state = adapt(state, d, params)``.

Only non-LayerNorm leaves are perturbed (Baselines' ``perturbable_vars``: "'LayerNorm' not in var.name").
Here a leaf is LayerNorm if a component of its key path (dict key, attribute or field name), lower-cased,
contains "layernorm" / "layer_norm" / "layer-norm", or is "ln", "ln<digits>" or starts with "ln_" /
"ln<digits>_" (e.g. "ln_scale", "ln1_bias"); pass ``perturbable`` to decide otherwise.
"""
import re

import jax
import jax.numpy as jnp

from lepjax.exploration.base import NoiseProcess
from lepjax.exploration.params import as_param
from lepjax.pytree import pytree_dataclass
from lepjax.validation import keyword_checked, positive_int, scalar

# AdaptiveParamNoiseSpec defaults (baselines/ddpg/noise.py): initial_stddev = desired_action_stddev
# = 0.1, adoption_coefficient = 1.01. Baselines' command line "adaptive-param_X" sets
# initial_stddev = desired_action_stddev = X; so does make_params(sigma=X).
DESIRED_ACTION_STDDEV = 0.1
ADOPTION_COEFFICIENT = 1.01
# Baselines ddpg learn(param_noise_adaption_interval=50): training steps between two adaptations.
ADAPTATION_INTERVAL = 50
BOUNDS = {"sigma": dict(low=0.0), "initial_stddev": dict(low=0.0), "adoption_coefficient": dict(low=1.0)}

_LAYER_NORM = re.compile(r"layer[_-]?norm")
_LN_COMPONENT = re.compile(r"ln\d*([_-].*)?")


@pytree_dataclass
class ParamNoiseParams:
    """Scalars (float32). sigma: desired action stddev (>= 0), action units; initial_stddev: the
    parameter stddev at init (>= 0), parameter units; adoption_coefficient: factor per adaptation (>= 1)."""

    sigma: jax.Array
    initial_stddev: jax.Array
    adoption_coefficient: jax.Array


@pytree_dataclass
class ParamNoiseState:
    """stddev: () float32, the current stddev of the parameter perturbation."""

    stddev: jax.Array


def make_params(sigma=DESIRED_ACTION_STDDEV, initial_stddev=None, adoption_coefficient=ADOPTION_COEFFICIENT):
    """Validated params; ``initial_stddev`` defaults to ``sigma`` (Baselines' "adaptive-param_sigma")."""
    values = {"sigma": sigma, "initial_stddev": sigma if initial_stddev is None else initial_stddev,
              "adoption_coefficient": adoption_coefficient}
    params = ParamNoiseParams(**{f: as_param(f"param_noise {f}", values[f], **b) for f, b in BOUNDS.items()})
    check_params(params)
    return params


def check_params(params: ParamNoiseParams) -> None:
    """ValueError for a non-scalar or (concrete) out-of-range value."""
    for field in ("sigma", "initial_stddev", "adoption_coefficient"):
        scalar(None, f"param_noise {field}", getattr(params, field))
    for field, bounds in BOUNDS.items():
        as_param(f"param_noise {field}", getattr(params, field), **bounds)


def is_not_layer_norm(path) -> bool:
    """True unless a component of the pytree key ``path`` names a LayerNorm (see module docstring)."""
    for entry in path:
        name = str(getattr(entry, "key", getattr(entry, "name", getattr(entry, "idx", entry)))).lower()
        if _LAYER_NORM.search(name) or _LN_COMPONENT.fullmatch(name):
            return False
    return True


def perturb_params(key, actor_params, stddev, perturbable=is_not_layer_norm):
    """``actor_params`` with N(0, stddev^2) added to every floating leaf whose path is ``perturbable``.

    stddev: () float32 (``state.stddev``); other leaves are returned as they are (same objects).
    """
    leaves_with_path, treedef = jax.tree_util.tree_flatten_with_path(actor_params)
    keys = jax.random.split(key, max(len(leaves_with_path), 1))
    out = []
    for k, (path, leaf) in zip(keys, leaves_with_path):
        leaf_arr = jnp.asarray(leaf)
        if perturbable(path) and jnp.issubdtype(leaf_arr.dtype, jnp.floating):
            noise = jax.random.normal(k, leaf_arr.shape, leaf_arr.dtype)
            out.append(leaf_arr + jnp.asarray(stddev, leaf_arr.dtype) * noise)
        else:
            out.append(leaf)
    return jax.tree_util.tree_unflatten(treedef, out)


def action_distance(actions, perturbed_actions) -> jax.Array:
    """Baselines' adaptive_policy_distance: sqrt(mean((a - a_perturbed)^2)) over all elements, () float32."""
    actions = jnp.asarray(actions)
    perturbed_actions = jnp.asarray(perturbed_actions)
    if actions.shape != perturbed_actions.shape:
        raise ValueError(
            f"action_distance: shapes differ, actions {actions.shape} vs perturbed {perturbed_actions.shape}"
        )
    return jnp.sqrt(jnp.mean(jnp.square(actions - perturbed_actions)))


def adapt(state: ParamNoiseState, distance, params: ParamNoiseParams) -> ParamNoiseState:
    """AdaptiveParamNoiseSpec.adapt: stddev / coef if distance > sigma, else stddev * coef."""
    coef = params.adoption_coefficient
    factor = jnp.where(distance > params.sigma, 1.0 / coef, coef)
    return ParamNoiseState(stddev=state.stddev * factor)


def make_param_noise(action_size: int) -> NoiseProcess:
    """Parameter noise seen through the action-noise interface: zero noise, state = current stddev."""
    action_size = positive_int(None, "action_size", action_size)

    def init(key, params: ParamNoiseParams) -> ParamNoiseState:
        check_params(params)
        return ParamNoiseState(stddev=jnp.asarray(params.initial_stddev, jnp.float32))

    def reset(key, state: ParamNoiseState, params: ParamNoiseParams) -> ParamNoiseState:
        return state

    def sample(key, state: ParamNoiseState, obs, t, params: ParamNoiseParams):
        return jnp.zeros((action_size,), jnp.float32), state

    return NoiseProcess(
        "param_noise", action_size, keyword_checked("param_noise", make_params), init, reset, sample
    )
