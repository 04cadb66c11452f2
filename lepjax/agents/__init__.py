"""Agents: DDPG (``baselines`` / ``lillicrap`` presets) and PPO (``baselines`` ppo2 MuJoCo defaults).

Every agent has the same API::

    cfg = agent.make_config(preset, **overrides)      # static settings, validated (ValueError)
    hp = agent.make_hparams(cfg, **overrides)         # float32 arrays; may differ across lanes
    trainer = agent.make_train(cfg, env)
    out = trainer.train(key, env_params, hp)          # pure: jax.jit(jax.vmap(trainer.train)) for lanes
    out.params, out.curve, out.metrics                # curve: (n_evals,) at trainer.eval_steps
    state = trainer.init(key, env_params, hp)         # chunked form of the same computation
    state, metrics = trainer.train_chunk(state, n_cycles)
    trainer.act(out.params, obs)                      # deterministic action for one observation
    common.save_state(path, state); common.load_state(path, like=state)

Modules: ``loop`` (the chunked training loop and config scaffolding every agent shares: ``init`` /
``cycle`` / ``params_of`` / ``act`` in, ``Trainer`` out), ``ddpg`` (+ ``ddpg_networks``), ``ppo`` (+
``ppo_losses``: GAE and the losses as pure functions), ``common`` (environment wrapping, tree helpers,
checkpoints). Input checks: ``lepjax.validation``.

Lanes: ``jax.vmap`` over keys (seeds), ``env_params`` (task instances) and ``hp`` (hyperparameter
values, ``lepjax.exploration.stack_params`` to stack) — any combination, flattened to one axis.

Environments: any object following the ``lepjax.envs.base`` protocol, not only ours:
  * ``observation_size``, ``action_size``, ``episode_length``: positive ints;
  * ``reset(key, params) -> (obs, state)``, obs (observation_size,) float32;
  * ``step(key, state, action, params) -> (obs, state, reward, done, info)`` with action
    (action_size,) in [-1, 1], reward a float32 scalar, done a bool scalar and ``info`` a dict holding
    ``terminated`` and ``truncated`` (bool scalars; without them every ``done`` counts as terminal);
  * all functions single-example, pure and traceable (jit / vmap / scan); state and params pytrees.
Pass the plain environment: the agents wrap it in ``lepjax.envs.AutoReset`` for training and run
evaluation episodes (``lepjax.evaluation``) on it directly. ``env.sample_params`` is not used by the
agents (``env_params`` are an argument).
"""
from lepjax.agents import common, ddpg, loop, ppo
from lepjax.agents.common import load_state, save_state

__all__ = ["common", "ddpg", "loop", "ppo", "save_state", "load_state"]
