"""The chunked, checkpointable training loop every agent shares, and the config scaffolding around it.

An agent (``ddpg``, ``ppo``) keeps only what is its own and hands ``make_trainer`` four functions of one
lane (``jax.vmap`` them for many):

  init(key, env_params, hparams) -> state    a pytree (dataclass with ``.replace``) holding at least
                                             ``key``, ``env_steps`` (int32, all envs), ``curve``
                                             (n_evals,) float32 NaN until recorded, and ``env_params``
  cycle(state) -> (state, metrics)           one cycle of ``config.cycle_steps`` env steps and its
                                             gradient steps; metrics a dict of scalars
  params_of(state) -> params                 what acting needs
  act(params, obs) -> action                 deterministic, for evaluation

``make_trainer`` adds what is the same for all of them::

    state, metrics = trainer.train_chunk(state, n_cycles)   # n_cycles: a multiple of cycles_per_eval
    out = trainer.train(key, env_params, hparams)           # init + train_chunk(n_cycles): pure

Every ``cycles_per_eval`` cycles (``eval_every`` env steps) ``eval_episodes`` noise-free episodes
(``lepjax.evaluation.evaluate``, on the plain environment) give one point of ``state.curve``. Chunks
compose: k chunks of n cycles equal one of k n, bit for bit, and a state saved between chunks
(``common.save_state``) resumes exactly. Steps past ``total_steps`` are trained but not recorded.
Schedules that span the whole run (PPO's annealed learning rate) end at ``config.n_cycles`` whatever
the chunking.
"""
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.evaluation import evaluate
from lepjax.validation import dataclass_from_preset, known_keys, positive_int, scalar


class AgentConfig:
    """Mixin of the agents' frozen config dataclasses (a ``preset`` field first): presets and the loop's
    lengths. Class attributes: ``WHO`` (the agent's name in messages), ``PRESETS`` ({name: field
    overrides}, the first the default) and ``CYCLE`` (the formula of ``cycle_steps``, for messages);
    fields ``total_steps``, ``eval_every`` (env steps, all envs of a lane together); property
    ``cycle_steps`` (env steps per cycle)."""

    WHO = "agent"
    PRESETS = {}
    CYCLE = "cycle_steps"

    @classmethod
    def from_preset(cls, preset: str = None, **overrides):
        """The ``preset`` config (default: the first of ``PRESETS``) with ``overrides`` (fields), validated."""
        preset = next(iter(cls.PRESETS)) if preset is None else preset
        return dataclass_from_preset(cls, cls.WHO, cls.PRESETS, preset, overrides)

    @property
    def cycles_per_eval(self) -> int:
        return self.eval_every // self.cycle_steps

    @property
    def n_cycles(self) -> int:
        return self.total_steps // self.cycle_steps

    @property
    def n_evals(self) -> int:
        return self.total_steps // self.eval_every

    def check_schedule(self, who: str, cycle_value: str) -> None:
        """ValueError unless eval_every is a multiple of cycle_steps (``cycle_value``: its value as
        written in the message) and total_steps one of eval_every."""
        if self.eval_every % self.cycle_steps:
            raise ValueError(f"{who}: eval_every {self.eval_every} must be a multiple of {self.CYCLE} = {cycle_value}")
        if self.total_steps % self.eval_every:
            raise ValueError(f"{who}: total_steps {self.total_steps} must be a multiple of eval_every {self.eval_every}")


def eval_grid(total_steps: int, eval_every: int) -> np.ndarray:
    """Env steps at which the evaluation curve is recorded: eval_every, 2 eval_every, ..., total_steps."""
    return np.arange(1, total_steps // eval_every + 1, dtype=np.int64) * eval_every


def preset_hparams(who: str, defaults: dict, overrides: dict) -> dict:
    """``defaults`` with ``overrides`` (names checked) as float32 0-D arrays, one value per lane."""
    known_keys(who, "hyperparameter", overrides, sorted(defaults))
    values = {**defaults, **overrides}
    for name, v in values.items():
        scalar(who, name, v)
    return {name: jnp.asarray(v, jnp.float32) for name, v in values.items()}


def episode_metrics(ended_returns, dones, env_steps) -> dict:
    """A cycle's episode metrics from its steps' ``dones`` (bool) and ``ended_returns`` (the return of
    the episode ending there, 0 elsewhere), same shape: ``episode_return`` (mean over the episodes
    that ended; NaN if none), ``episodes`` (int32 count) and ``env_steps`` (the state's counter)."""
    n_done = jnp.sum(dones)
    return {"episode_return": jnp.where(n_done > 0, jnp.sum(ended_returns) / jnp.maximum(n_done, 1), jnp.nan),
            "episodes": n_done.astype(jnp.int32), "env_steps": env_steps}


class TrainOutput(NamedTuple):
    params: Any  # the agent's acting params (``params_of`` of the final state)
    curve: jax.Array  # (n_evals,) noise-free mean returns at Trainer.eval_steps
    metrics: dict  # per cycle (n_cycles, ...): losses, episode_return (NaN if none ended), ...; per curve
    # point (n_evals,): eval_return, eval_step


class Trainer(NamedTuple):
    config: Any
    eval_steps: Any  # numpy (n_evals,) env steps of the curve points
    init: Any  # (key, env_params, hparams) -> state
    train_chunk: Any  # (state, n_cycles) -> (state, metrics); n_cycles static
    train: Any  # (key, env_params, hparams) -> TrainOutput
    act: Any  # (params, obs) -> action (deterministic)
    noise: Any = None  # DDPG: the exploration process (a NoiseProcess); PPO: None (the policy explores)


def make_trainer(config: AgentConfig, env, who: str, *, init, cycle, params_of, act, noise=None) -> Trainer:
    """The ``Trainer`` of an agent's ``init`` / ``cycle`` / ``params_of`` / ``act`` (module docstring);
    ``env``: the plain (unwrapped) environment the evaluation episodes run on."""

    def period(s, _):
        s, metrics = jax.lax.scan(lambda c, _: cycle(c), s, None, length=config.cycles_per_eval)
        key, k_eval = jax.random.split(s.key)
        params = params_of(s)
        ret = evaluate(env, lambda o: act(params, o), k_eval, s.env_params, config.eval_episodes)
        idx = s.env_steps // config.eval_every - 1
        s = s.replace(key=key, curve=s.curve.at[idx].set(ret, mode="drop"))
        return s, (metrics, ret, s.env_steps)

    def train_chunk(s, n_cycles: int):
        """``n_cycles`` cycles (a multiple of ``config.cycles_per_eval``): (state, metrics per cycle plus
        ``eval_return`` / ``eval_step`` per curve point reached)."""
        n = positive_int(who, "n_cycles", n_cycles)
        if n % config.cycles_per_eval:
            raise ValueError(
                f"{who}: n_cycles {n} must be a multiple of cycles_per_eval {config.cycles_per_eval} "
                f"(eval_every {config.eval_every} / ({config.CYCLE}) {config.cycle_steps})"
            )
        s, (metrics, rets, steps) = jax.lax.scan(period, s, None, length=n // config.cycles_per_eval)
        metrics = jax.tree.map(lambda x: x.reshape((n,) + x.shape[2:]), metrics)
        metrics["eval_return"] = rets
        metrics["eval_step"] = steps
        return s, metrics

    def train(key, env_params, hparams) -> TrainOutput:
        s = init(key, env_params, hparams)
        s, metrics = train_chunk(s, config.n_cycles)
        return TrainOutput(params_of(s), s.curve, metrics)

    return Trainer(config, eval_grid(config.total_steps, config.eval_every), init, train_chunk, train, act, noise)


__all__ = ["AgentConfig", "Trainer", "TrainOutput", "episode_metrics", "eval_grid", "make_trainer", "preset_hparams"]
