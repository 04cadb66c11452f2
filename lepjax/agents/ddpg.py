"""DDPG (Lillicrap et al. 2016) as in OpenAI Baselines (2018), pure JAX, one jitted program per run set.

Usage::

    cfg = ddpg.make_config("baselines", exploration="ou", total_steps=200_000)
    hp = ddpg.make_hparams(cfg, noise={"sigma": 0.3})        # arrays; stack_params for many lanes
    trainer = ddpg.make_train(cfg, env)
    out = jax.jit(jax.vmap(trainer.train))(keys, env_params, hps)   # lanes: seeds x instances x values
    out.curve            # (lanes, n_evals) noise-free mean returns at trainer.eval_steps
    action = trainer.act(out.params, obs)                         # deterministic policy (one lane)

Chunked (notebooks, progress bars, checkpoints, resume)::

    state = trainer.init(key, env_params, hp)
    for _ in range(k):
        state, metrics = trainer.train_chunk(state, n_cycles)  # jit(train_chunk, static_argnums=1)
        common.save_state(path, state)

What a cycle does (Baselines ``ddpg/training.py``): ``rollout_steps`` (100) env steps with the
behaviour policy, each stored in the replay ring and folded into the observation statistics, then
``train_steps`` (50) gradient steps, each followed by a soft target update. Every ``eval_every`` env
steps (a multiple of ``rollout_steps * num_envs``) ``eval_episodes`` noise-free episodes give one point
of the curve. One environment per lane by default (Baselines' default), wrapped in
``lepjax.envs.AutoReset``; ``num_envs`` E > 1 steps E environments of the lane's task instance together
(Baselines ``VecEnv``): a cycle then collects ``rollout_steps * E`` transitions before its
``train_steps`` gradient steps, each env with its own noise state (reset at its own episode starts).
``total_steps`` and ``eval_every`` count transitions over all E envs. E > 1 trades gradient steps per
transition for parallel physics (a GPU runs E x lanes envs per step at about the latency of one).

Choices (all from Baselines unless marked):
  * Networks: actor obs -> hidden (LayerNorm + ReLU) -> tanh; critic with the action concatenated
    after the first hidden layer (``critic_action_layer=1``, Baselines ``ddpg/models.py`` and Lillicrap
    et al. Sec. 7: "actions were not included until the 2nd hidden layer of Q"; 0 concatenates it to the
    observation as later Baselines versions do). Final layers U(+-3e-3). ``baselines`` preset: hidden
    weights Glorot uniform, biases 0 (``tf.layers.dense`` defaults), LayerNorm eps 1e-12
    (``tc.layers.layer_norm``); ``lillicrap`` preset: 400-300, fan-in uniform hidden weights and biases,
    final biases U(+-3e-3), tau 0.001, otherwise the same (LayerNorm instead of the paper's batch norm).
  * Observations normalised by running mean/std (``mpi_running_mean_std``: var floor 1e-2), clipped
    to +-5, for actor, critic and target networks; the replay stores raw observations.
  * Critic loss mean((Q(s, a) - y)^2), y = r + gamma (1 - terminated) Q'(s', mu'(s')); L2 1e-2 on the
    critic's hidden kernels (not its output layer, as later Baselines: ``'output' not in var.name``);
    actor loss -mean(Q(s, mu(s))); both gradients from the same pre-update parameters; Adam in
    Baselines' ``MpiAdam`` form (eps added to the uncorrected sqrt(v), ``eps_hat=True``).
  * Truncated episodes bootstrap (only ``terminated`` stops it): ours, Baselines stores ``done``.
  * Exploration: any ``lepjax.exploration`` process (by name, or a ``NoiseProcess`` object, e.g. LEP):
    ``noise, state = process.sample(key, state, obs_normalised, t, hparams.noise)``, action
    ``clip(mu(s) + noise, -1, 1)``; ``reset`` at every episode start; never annealed. The process sees
    the *normalised, clipped* observation (the raw one if ``process.obs_input == "raw"``, as for LEP)
    and the step t within the episode. ``param_noise`` acts with
    a copy of the actor perturbed (``perturb_params`` with the current stddev) at each episode start
    with one env, at each cycle start with E > 1 (Baselines ``agent.reset()``: at ``done`` if
    nenvs == 1, else at every cycle, "impossible to reset agent at the end of the episode in each of
    the environments"), one copy per env (ours: Baselines' VecEnv shares one copy, its MPI workers
    each perturb their own), and adapts the stddev before gradient steps t = 0, 50, 100, ... of
    each cycle (``param_noise_interval``) on a replay batch once the replay holds one (Baselines
    ``adapt_param_noise`` at ``t_train % param_noise_adaption_interval == 0``).
Everything a lane needs (key, task instance, hyperparameters) is an argument: no host callbacks.
"""
import dataclasses
from typing import Any, Union

import jax
import jax.numpy as jnp

from lepjax import exploration, normalize, replay, validation
from lepjax.agents import common, loop
from lepjax.agents.ddpg_networks import actor_apply, actor_init, critic_apply, critic_init, critic_l2_predicate
from lepjax.agents.loop import Trainer, TrainOutput  # noqa: F401  (ddpg.Trainer / ddpg.TrainOutput)
from lepjax.exploration import NOISE_NAMES, NoiseProcess, param_noise
from lepjax.nn import BASELINES_LAYER_NORM_EPS
from lepjax.optim import adam, add_l2, apply_updates, chain, flatten
from lepjax.pytree import pytree_dataclass

WHO = "ddpg"
EXPLORE_STATS = ("abs_noise", "noise", "noise_sq", "abs_action")
"""Per action dimension, summed over every training env step in ``DDPGState.explore``: |eps|, eps,
eps^2 of the exploration (for param_noise: the perturbed actor's action minus the actor's) and |mu(s)|
of the policy (issue 14: tell "explores better" from "explores more")."""
INITS = ("glorot", "fan_in")

PRESETS = {
    # OpenAI Baselines DDPG (ddpg/ddpg.py learn() defaults and ddpg/models.py); SPEC.md section 4.
    "baselines": dict(
        config=dict(hidden=(64, 64), init="glorot", ln_eps=BASELINES_LAYER_NORM_EPS, exploration="param_noise"),
        hparams=dict(actor_lr=1e-4, critic_lr=1e-3, critic_l2=1e-2, gamma=0.99, tau=0.01),
        # Baselines' default noise_type "adaptive-param_0.2".
        noise={"param_noise": {"sigma": 0.2}},
    ),
    # Lillicrap et al. 2016, Sec. 7: 400-300, tau 0.001, fan-in init, OU(theta 0.15, sigma 0.2).
    "lillicrap": dict(
        config=dict(hidden=(400, 300), init="fan_in", ln_eps=BASELINES_LAYER_NORM_EPS, exploration="ou"),
        hparams=dict(actor_lr=1e-4, critic_lr=1e-3, critic_l2=1e-2, gamma=0.99, tau=0.001),
        noise={"ou": {"sigma": 0.2}},
    ),
}
PRESET_NAMES = tuple(PRESETS)


@dataclasses.dataclass(frozen=True)
class DDPGConfig(loop.AgentConfig):
    """Static settings (shapes, loop lengths, choices). Numbers that may vary across lanes are in
    ``DDPGHParams``. Build with ``make_config(preset, **overrides)``; validated on construction."""

    WHO = WHO
    PRESETS = {name: p["config"] for name, p in PRESETS.items()}
    CYCLE = "rollout_steps * num_envs"

    preset: str = "baselines"
    hidden: tuple = (64, 64)
    init: str = "glorot"  # "glorot": Baselines (Glorot weights, zero biases); "fan_in": Lillicrap et al.
    ln_eps: float = BASELINES_LAYER_NORM_EPS
    critic_action_layer: int = 1  # critic layer whose input gets the action appended (0 = with the obs)
    batch_size: int = 64
    replay_capacity: int = 1_000_000  # sized explicitly (Baselines Memory(limit=int(1e6))); a multiple of num_envs
    replay_dtype: str = "float32"  # storage of observations / actions in the ring (lepjax.replay): or "float16"
    rollout_steps: int = 100  # Baselines nb_rollout_steps (steps of all num_envs envs)
    num_envs: int = 1  # envs per lane stepped together (Baselines VecEnv nenvs; its default 1)
    train_steps: int = 50  # Baselines nb_train_steps
    total_steps: int = 1_024_000  # env steps per lane (Baselines: 500 epochs x 20 x 100 = 1e6; ours: 20 x 51_200)
    eval_every: int = 51_200  # env steps between curve points (multiple of cycle_steps); ours: the
    # smallest grid shared with PPO (51_200 = 512 DDPG cycles = 25 ppo2 updates of 2048 steps)
    eval_episodes: int = 10  # noise-free episodes per curve point; ours
    exploration: Union[str, NoiseProcess] = "param_noise"
    noise_static: tuple = ()  # extra static settings for make_noise, ((name, value), ...)
    param_noise_interval: int = 50  # Baselines param_noise_adaption_interval
    normalize_obs: bool = True
    obs_clip: float = normalize.DDPG_OBS_CLIP

    def __post_init__(self):
        validation.one_of(WHO, "preset", self.preset, PRESET_NAMES)
        object.__setattr__(self, "hidden", validation.hidden_sizes(WHO, self.hidden))
        validation.one_of(WHO, "init", self.init, INITS)
        validation.positive_fields(WHO, self, floats=("ln_eps",))
        cal = self.critic_action_layer
        if isinstance(cal, bool) or not isinstance(cal, int) or not 0 <= cal <= len(self.hidden):
            raise ValueError(f"{WHO}: critic_action_layer must be an int in [0, {len(self.hidden)}], got {cal!r}")
        validation.positive_fields(WHO, self, ints=("batch_size", "replay_capacity", "rollout_steps", "num_envs",
                                                    "train_steps", "total_steps", "eval_every", "eval_episodes",
                                                    "param_noise_interval"))
        if self.replay_capacity < self.batch_size:
            raise ValueError(
                f"{WHO}: replay_capacity {self.replay_capacity} is smaller than batch_size {self.batch_size}"
            )
        self.check_schedule(WHO, f"{self.rollout_steps} * {self.num_envs}")
        if self.replay_capacity % self.num_envs:
            raise ValueError(f"{WHO}: replay_capacity {self.replay_capacity} must be a multiple of num_envs {self.num_envs}")
        if self.replay_dtype not in replay.DTYPES:
            raise ValueError(f"{WHO}: replay_dtype must be one of {sorted(replay.DTYPES)}, got {self.replay_dtype!r}")
        if isinstance(self.exploration, str):
            if self.exploration not in NOISE_NAMES:
                raise ValueError(
                    f"{WHO}: unknown exploration process {self.exploration!r}; valid: {list(NOISE_NAMES)} "
                    "or a lepjax.exploration.NoiseProcess"
                )
        elif not isinstance(self.exploration, NoiseProcess):
            raise ValueError(f"{WHO}: exploration must be a name or a NoiseProcess, got {self.exploration!r}")
        static = dict(self.noise_static) if not isinstance(self.noise_static, dict) else self.noise_static
        object.__setattr__(self, "noise_static", tuple(sorted(static.items())))
        validation.positive_fields(WHO, self, floats=("obs_clip",))

    @property
    def cycle_steps(self) -> int:
        """Transitions collected per cycle: rollout_steps * num_envs."""
        return self.rollout_steps * self.num_envs

    @property
    def noise_name(self) -> str:
        return self.exploration if isinstance(self.exploration, str) else self.exploration.name


make_config = DDPGConfig.from_preset  # (preset="baselines" or "lillicrap", **DDPGConfig fields) -> DDPGConfig


@pytree_dataclass
class DDPGHParams:
    """Scalars (float32) that may differ across lanes; ``noise``: the exploration process' params."""

    actor_lr: jax.Array
    critic_lr: jax.Array
    critic_l2: jax.Array
    gamma: jax.Array
    tau: jax.Array
    noise: Any


def check_hparams(hp: DDPGHParams) -> None:
    """ValueError for a concrete out-of-range value (traced values pass)."""
    for name in ("actor_lr", "critic_lr", "critic_l2"):
        validation.check_range(WHO, name, getattr(hp, name), 0.0, float("inf"))
    validation.check_range(WHO, "gamma", hp.gamma, 0.0, 1.0)
    validation.check_range(WHO, "tau", hp.tau, 0.0, 1.0, low_open=True)


def make_hparams(config: DDPGConfig, *, noise=None, **overrides) -> DDPGHParams:
    """The preset's hyperparameters with ``overrides`` (actor_lr, critic_lr, critic_l2, gamma, tau), as
    float32 arrays. ``noise``: a dict of overrides for the process' ``make_params`` (e.g.
    ``{"sigma": 0.3}``) merged over the preset's, or a ready params pytree."""
    preset = PRESETS[config.preset]
    values = loop.preset_hparams(WHO, preset["hparams"], overrides)
    if noise is None or isinstance(noise, dict):
        defaults = preset["noise"].get(config.noise_name, {}) if isinstance(config.exploration, str) else {}
        kwargs = {**defaults, **(noise or {})}
        if isinstance(config.exploration, str):
            noise = exploration.default_params(config.exploration, **kwargs)
        else:
            noise = config.exploration.make_params(**kwargs)
    hp = DDPGHParams(noise=noise, **values)
    check_hparams(hp)
    return hp


@pytree_dataclass
class DDPGParams:
    """What acting needs: actor and critic params and the observation statistics."""

    actor: Any
    critic: Any
    obs_rms: normalize.RunningMeanStd


@pytree_dataclass
class DDPGState:
    """Everything one lane's training carries; a pytree (save with ``common.save_state``)."""

    actor: Any
    critic: Any
    target_actor: Any
    target_critic: Any
    actor_opt: Any
    critic_opt: Any
    obs_rms: normalize.RunningMeanStd
    buffer: replay.ReplayBuffer
    env_state: Any  # per env, like obs, t, noise_state, episode_return: leading axis (num_envs,) if > 1
    obs: jax.Array  # current raw observation
    t: jax.Array  # step within the current episode (int32)
    noise_state: Any
    behaviour_actor: Any  # perturbed actor (param_noise) or None
    key: jax.Array
    env_steps: jax.Array  # int32
    grad_steps: jax.Array  # int32
    episode_return: jax.Array  # return of the running training episode
    curve: jax.Array  # (n_evals,) float32, NaN until recorded
    explore: jax.Array  # (n_evals, 4, act) per curve period, sums over its training env steps of EXPLORE_STATS
    env_params: Any
    hparams: DDPGHParams


# --------------------------------------------------------------------------- the trainer

def _noise_process(config, env):
    if isinstance(config.exploration, NoiseProcess):
        if config.exploration.action_size != env.action_size:
            raise ValueError(
                f"{WHO}: exploration process has action_size {config.exploration.action_size}, "
                f"the environment {env.action_size}"
            )
        return config.exploration
    static = dict(config.noise_static)
    if config.exploration in ("pink", "colored"):
        static.setdefault("episode_length", env.episode_length)
    if config.exploration == "gsde":
        static.setdefault("feature_size", env.observation_size)
    return exploration.make_noise(config.exploration, env.action_size, **static)


def make_train(config: DDPGConfig, env) -> Trainer:
    """The DDPG trainer of ``config`` on ``env`` (any ``lepjax.envs`` protocol object, not wrapped)."""
    if not isinstance(config, DDPGConfig):
        raise ValueError(f"{WHO}: config must be a DDPGConfig (make_config), got {type(config).__name__}")
    validation.check_env(env, WHO)
    obs_size, act_size = int(env.observation_size), int(env.action_size)
    noise = _noise_process(config, env)
    use_param_noise = noise.name == "param_noise"
    train_env = common.auto_reset(env)
    n_critic_layers = len(config.hidden) + 1
    E = config.num_envs

    def per_env(fn):
        """``fn`` of one env's arrays, vmapped over the env axis of every argument when E > 1."""
        return fn if E == 1 else jax.vmap(fn)

    def env_keys(key):
        return key if E == 1 else jax.random.split(key, E)

    def norm(rms, obs):
        if not config.normalize_obs:
            return obs
        return normalize.normalize(rms, obs, clip=config.obs_clip, eps=0.0, min_var=normalize.DDPG_MIN_VAR)

    def optimizers(hp):
        actor_opt = flatten(adam(hp.actor_lr, eps_hat=True))
        l2 = add_l2(hp.critic_l2, critic_l2_predicate(n_critic_layers))
        critic_opt = chain(l2, flatten(adam(hp.critic_lr, eps_hat=True)))
        return actor_opt, critic_opt

    def act(params: DDPGParams, obs):
        return actor_apply(config, params.actor, norm(params.obs_rms, obs))

    def init(key, env_params, hparams: DDPGHParams) -> DDPGState:
        check_hparams(hparams)
        k_actor, k_critic, k_env, k_noise, k_perturb, key = jax.random.split(key, 6)
        actor = actor_init(k_actor, config, obs_size, act_size)
        critic = critic_init(k_critic, config, obs_size, act_size)
        actor_opt, critic_opt = optimizers(hparams)
        obs, env_state = per_env(lambda k: train_env.reset(k, env_params))(env_keys(k_env))
        noise_state = per_env(lambda k: noise.init(k, hparams.noise))(env_keys(k_noise))
        behaviour = None
        if use_param_noise:  # each env acts with its own perturbed copy, drawn at its episode starts
            behaviour = per_env(lambda k, ns: param_noise.perturb_params(k, actor, ns.stddev))(
                env_keys(k_perturb), noise_state)
        env_shape = () if E == 1 else (E,)
        return DDPGState(
            actor=actor, critic=critic, target_actor=actor, target_critic=critic,
            actor_opt=actor_opt.init(actor), critic_opt=critic_opt.init(critic),
            obs_rms=normalize.init((obs_size,), normalize.DDPG_RMS_EPSILON),
            buffer=replay.init(config.replay_capacity, obs_size, act_size, streams=E, dtype=config.replay_dtype,
                               episode_length=int(getattr(env, "min_episode_length", env.episode_length))),
            env_state=env_state, obs=jnp.asarray(obs, jnp.float32), t=jnp.zeros(env_shape, jnp.int32),
            noise_state=noise_state, behaviour_actor=behaviour, key=key,
            env_steps=jnp.zeros((), jnp.int32), grad_steps=jnp.zeros((), jnp.int32),
            episode_return=jnp.zeros(env_shape, jnp.float32),
            curve=jnp.full((config.n_evals,), jnp.nan, jnp.float32),
            explore=jnp.zeros((config.n_evals, len(EXPLORE_STATS), act_size), jnp.float32),
            env_params=env_params, hparams=hparams,
        )

    def env_step(s: DDPGState, _):
        hp = s.hparams
        key, k_noise, k_env, k_reset, k_perturb = jax.random.split(s.key, 5)

        def one_env(k_noise, k_env, k_reset, k_perturb, env_state, obs, t, noise_state, behaviour, ep_ret):
            obs_n = norm(s.obs_rms, obs)
            actor = behaviour if use_param_noise else s.actor
            # a process with ``obs_input == "raw"`` (LEP: it normalises with its own training statistics)
            # gets the raw observation; all others the agent's normalised, clipped one.
            noise_obs = obs if getattr(noise, "obs_input", "normalized") == "raw" else obs_n
            eps, noise_state = noise.sample(k_noise, noise_state, noise_obs, t, hp.noise)
            mu = actor_apply(config, actor, obs_n)
            action = jnp.clip(mu + eps, -1.0, 1.0)
            if use_param_noise:  # for the statistics: the perturbed actor's departure from the actor
                mu_actor = actor_apply(config, s.actor, obs_n)
                eps, mu = eps + mu - mu_actor, mu_actor
            obs2, env_state, reward, done, info = train_env.step(k_env, env_state, action, s.env_params)
            terminated, truncated = common.env_flags(done, info)
            noise_state = common.tree_where(done, noise.reset(k_reset, noise_state, hp.noise), noise_state)
            if use_param_noise and E == 1:  # one env: a fresh copy at its episode starts (Baselines nenvs == 1)
                fresh = param_noise.perturb_params(k_perturb, s.actor, noise_state.stddev)
                behaviour = common.tree_where(done, fresh, behaviour)
            ep_ret = ep_ret + reward
            transition = (obs, action, reward, info["terminal_obs"], terminated, truncated)
            carry = (env_state, jnp.asarray(obs2, jnp.float32), jnp.where(done, 0, t + 1), noise_state, behaviour,
                     jnp.where(done, 0.0, ep_ret))
            stats = jnp.stack([jnp.abs(eps), eps, jnp.square(eps), jnp.abs(mu)])
            return transition, carry, (jnp.where(done, ep_ret, 0.0), done, stats)

        transition, carry, (ep_returns, dones, stats) = per_env(one_env)(
            env_keys(k_noise), env_keys(k_env), env_keys(k_reset), env_keys(k_perturb), s.env_state, s.obs, s.t,
            s.noise_state, s.behaviour_actor, s.episode_return)
        if E == 1:
            buffer = replay.add(s.buffer, *transition)
            obs_batch = s.obs[None]
        else:
            buffer = replay.add_batch(s.buffer, *transition)
            obs_batch = s.obs
        obs_rms = normalize.update(s.obs_rms, obs_batch) if config.normalize_obs else s.obs_rms
        env_state, obs, t, noise_state, behaviour, ep_ret = carry
        s = s.replace(
            obs_rms=obs_rms, buffer=buffer, env_state=env_state, obs=obs, t=t, noise_state=noise_state,
            behaviour_actor=behaviour, key=key, env_steps=s.env_steps + E, episode_return=ep_ret,
            explore=s.explore.at[jnp.minimum(s.env_steps // config.eval_every, config.n_evals - 1)].add(
                stats if E == 1 else jnp.sum(stats, axis=0)),
        )
        return s, (ep_returns, dones)

    def train_step(s: DDPGState, _, adapt=False):
        """One gradient step; ``adapt`` (static): first adapt the param-noise stddev on a replay batch."""
        hp = s.hparams
        key, k_batch, k_adapt, k_adapt_batch = jax.random.split(s.key, 4)
        noise_state = s.noise_state
        if adapt:
            ab = replay.sample(k_adapt_batch, s.buffer, config.batch_size)
            o = norm(s.obs_rms, ab.obs)
            stddev = noise_state.stddev if E == 1 else noise_state.stddev[0]  # the envs' stddevs adapt together
            adaptive = param_noise.perturb_params(k_adapt, s.actor, stddev)
            dist = param_noise.action_distance(actor_apply(config, s.actor, o), actor_apply(config, adaptive, o))
            due = s.buffer.size >= config.batch_size
            noise_state = common.tree_where(due, param_noise.adapt(noise_state, dist, hp.noise), noise_state)
        b = replay.sample(k_batch, s.buffer, config.batch_size)
        o, o2 = norm(s.obs_rms, b.obs), norm(s.obs_rms, b.next_obs)
        q_next = critic_apply(config, s.target_critic, o2, actor_apply(config, s.target_actor, o2))
        y = jax.lax.stop_gradient(b.reward + hp.gamma * (1.0 - b.terminated.astype(jnp.float32)) * q_next)

        def critic_loss(cp):
            return jnp.mean(jnp.square(critic_apply(config, cp, o, b.action) - y))

        def actor_loss(ap):
            return -jnp.mean(critic_apply(config, s.critic, o, actor_apply(config, ap, o)))

        c_loss, c_grad = jax.value_and_grad(critic_loss)(s.critic)
        a_loss, a_grad = jax.value_and_grad(actor_loss)(s.actor)
        actor_opt, critic_opt = optimizers(hp)
        a_upd, a_opt_state = actor_opt.update(a_grad, s.actor_opt, s.actor)
        c_upd, c_opt_state = critic_opt.update(c_grad, s.critic_opt, s.critic)
        actor = apply_updates(s.actor, a_upd)
        critic = apply_updates(s.critic, c_upd)
        s = s.replace(
            actor=actor, critic=critic, actor_opt=a_opt_state, critic_opt=c_opt_state,
            target_actor=common.soft_update(s.target_actor, actor, hp.tau),
            target_critic=common.soft_update(s.target_critic, critic, hp.tau),
            noise_state=noise_state, key=key, grad_steps=s.grad_steps + 1,
        )
        return s, (c_loss, a_loss)

    def gradient_steps(s: DDPGState):
        """The cycle's ``train_steps`` gradient steps; with param noise the stddev adapts before steps
        t = 0, interval, 2 interval, ... of the cycle (Baselines: ``t_train % interval == 0``), as blocks
        of one adapting step and interval - 1 plain ones, so no other step pays for the adaptation."""
        if not use_param_noise:
            return jax.lax.scan(train_step, s, None, length=config.train_steps)

        def block(s, n):  # one adapting step, then n - 1 plain ones: losses (n,), (n,)
            s, first = train_step(s, None, adapt=True)
            s, rest = jax.lax.scan(train_step, s, None, length=n - 1)
            return s, jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, rest)

        interval = config.param_noise_interval
        full, rest = divmod(config.train_steps, interval)
        losses = []
        if full:
            s, blocks = jax.lax.scan(lambda s, _: block(s, interval), s, None, length=full)
            losses.append(jax.tree.map(lambda x: x.reshape(-1), blocks))
        if rest:
            s, last = block(s, rest)
            losses.append(last)
        return s, jax.tree.map(lambda *xs: jnp.concatenate(xs), *losses)

    def cycle(s: DDPGState):
        """``rollout_steps`` env steps, then ``train_steps`` gradient steps; metrics of the cycle."""
        if use_param_noise and E > 1:  # several envs: fresh copies at every cycle start (Baselines nenvs > 1)
            key, k_perturb = jax.random.split(s.key)
            s = s.replace(key=key, behaviour_actor=per_env(lambda k, ns: param_noise.perturb_params(
                k, s.actor, ns.stddev))(env_keys(k_perturb), s.noise_state))
        s, (returns, dones) = jax.lax.scan(env_step, s, None, length=config.rollout_steps)
        s, (c_loss, a_loss) = gradient_steps(s)
        metrics = {"critic_loss": jnp.mean(c_loss), "actor_loss": jnp.mean(a_loss),
                   **loop.episode_metrics(returns, dones, s.env_steps)}
        if use_param_noise:
            metrics["param_noise_stddev"] = s.noise_state.stddev
        return s, metrics

    return loop.make_trainer(config, env, WHO, init=init, cycle=cycle, params_of=params_of, act=act, noise=noise)


def exploration_summary(explore, steps) -> dict:
    """Means over training steps from sums of ``EXPLORE_STATS`` (``DDPGState.explore`` summed over
    the periods wanted: (..., 4, act)) and the number of env steps they cover, ``steps`` (...):
    ``abs_noise`` mean |eps| and ``noise_std`` std of eps per action dimension (..., act), and
    ``noise_to_action`` = mean |eps| / mean |mu(s)| over all dimensions (...). Numpy in, numpy out."""
    import numpy as np  # noqa: PLC0415  (host-side summary)

    e = np.asarray(explore, np.float64)
    n = np.maximum(np.asarray(steps, np.float64), 1.0)[..., None]
    abs_noise, mean, sq, abs_act = (e[..., i, :] / n for i in range(len(EXPLORE_STATS)))
    return {"abs_noise": abs_noise, "noise_std": np.sqrt(np.maximum(sq - mean**2, 0.0)),
            "noise_to_action": abs_noise.mean(-1) / np.maximum(abs_act.mean(-1), 1e-12)}


def params_of(state: DDPGState) -> DDPGParams:
    """The acting params of a (chunked-training) state."""
    return DDPGParams(state.actor, state.critic, state.obs_rms)


__all__ = ["DDPGConfig", "DDPGHParams", "DDPGParams", "DDPGState", "TrainOutput", "Trainer", "PRESETS",
           "PRESET_NAMES", "make_config", "make_hparams", "make_train", "check_hparams", "params_of",
           "exploration_summary", "EXPLORE_STATS",
           "actor_init", "actor_apply", "critic_init", "critic_apply"]
