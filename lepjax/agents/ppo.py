"""PPO (Schulman et al. 2017) with OpenAI Baselines ppo2's MuJoCo defaults, pure JAX.

Same API as ``lepjax.agents.ddpg``: ``make_config`` / ``make_hparams`` / ``make_train(config, env)``
-> ``Trainer(init, train_chunk, train, act, ...)``; ``train(key, env_params, hparams)`` is pure, so
``jax.jit(jax.vmap(trainer.train))`` trains many lanes. A cycle is one PPO update: ``n_steps`` steps
of each of ``num_envs`` environments (``AutoReset``, all on the lane's task instance), then
``n_epochs`` passes over the batch in ``n_minibatches`` shuffled minibatches.

Baselines ppo2 (``ppo2/defaults.py`` mujoco(), ``ppo2/model.py``, ``common/vec_env/vec_normalize.py``):
  * 2048 steps per update, 32 minibatches, 10 epochs, lr 3e-4 annealed linearly to 0 over the updates
    (``lr * (1 - update / n_updates)``, update 0-based), clip range 0.2 (constant), lambda 0.95,
    gamma 0.99, entropy coefficient 0, value coefficient 0.5, gradient global-norm clip 0.5, Adam
    eps 1e-5 (TF's Adam: eps added to the uncorrected sqrt(v), ``eps_hat=True``).
  * ``value_network='copy'``: separate 64-64 tanh policy and value MLPs, orthogonal init (hidden gain
    sqrt 2, policy mean 0.01, value 1), zero biases; state-independent log-std initialised to 0.
  * Loss ``pg - ent_coef * entropy + vf_coef * vf``; clipped surrogate; clipped value loss
    ``0.5 mean(max((v - R)^2, (v_old + clip(v - v_old, +-clip) - R)^2))``; advantages normalised per
    minibatch (``(A - mean) / (std + 1e-8)``).
  * ``VecNormalize``: observations normalised by their running mean / variance (updated with every
    observation the envs return, before use), clipped to +-10; rewards divided by the running std of
    the discounted return ``ret = gamma ret + r`` (reset to 0 at episode ends), clipped to +-10. The
    rollout stores the normalised observations as they were seen.
Ours:
  * Truncated episodes bootstrap from V(terminal observation) (``bootstrap_truncation``; Baselines
    treats every ``done`` as terminal). The sampled action is clipped to [-1, 1] for the environment
    (the protocol's range); the unclipped sample is what the log-probabilities use.
  * Evaluation: the mean action (clipped), observations normalised with the current statistics.
"""
import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp

from lepjax import normalize, validation
from lepjax.agents import common, loop
from lepjax.agents import ppo_losses as losses
from lepjax.agents.loop import Trainer, TrainOutput  # noqa: F401  (ppo.Trainer / ppo.TrainOutput)
from lepjax.agents.ppo_losses import ADV_EPS, entropy, log_prob  # noqa: F401  (re-exported)
from lepjax.nn import PPO_HIDDEN_GAIN, PPO_POLICY_GAIN, PPO_VALUE_GAIN, orthogonal, zeros
from lepjax.nn.mlp import mlp_apply, mlp_init
from lepjax.optim import adam, apply_updates, chain, clip_by_global_norm, flatten, linear_schedule
from lepjax.pytree import pytree_dataclass

WHO = "ppo"

PRESETS = {
    # Baselines ppo2, defaults.py mujoco() + ppo2.learn() defaults.
    "baselines": dict(
        config=dict(hidden=(64, 64), n_steps=2048, n_minibatches=32, n_epochs=10, adam_eps=1e-5),
        hparams=dict(lr=3e-4, clip=0.2, gamma=0.99, lam=0.95, ent_coef=0.0, vf_coef=0.5, max_grad_norm=0.5),
    ),
}
PRESET_NAMES = tuple(PRESETS)


@dataclasses.dataclass(frozen=True)
class PPOConfig(loop.AgentConfig):
    """Static settings; numbers that may vary across lanes are in ``PPOHParams``."""

    WHO = WHO
    PRESETS = {name: p["config"] for name, p in PRESETS.items()}
    CYCLE = "n_steps * num_envs"

    preset: str = "baselines"
    hidden: tuple = (64, 64)
    n_steps: int = 2048  # steps per env per update (Baselines nsteps)
    num_envs: int = 1  # parallel envs per lane (Baselines MuJoCo runs: 1)
    n_minibatches: int = 32
    n_epochs: int = 10
    adam_eps: float = 1e-5
    anneal_lr: bool = True
    clip_value_loss: bool = True
    normalize_obs: bool = True
    normalize_reward: bool = True
    obs_clip: float = normalize.VECNORMALIZE_CLIP
    reward_clip: float = normalize.VECNORMALIZE_CLIP
    bootstrap_truncation: bool = True  # ours (see module docstring)
    total_steps: int = 1_024_000  # env steps per lane, all envs together (= 500 updates of 2048)
    eval_every: int = 51_200  # multiple of n_steps * num_envs; ours, the grid shared with DDPG
    eval_episodes: int = 10

    def __post_init__(self):
        validation.one_of(WHO, "preset", self.preset, PRESET_NAMES)
        object.__setattr__(self, "hidden", validation.hidden_sizes(WHO, self.hidden))
        validation.positive_fields(WHO, self, ints=("n_steps", "num_envs", "n_minibatches", "n_epochs", "total_steps",
                                                    "eval_every", "eval_episodes"),
                                   floats=("adam_eps", "obs_clip", "reward_clip"))
        if self.batch_size % self.n_minibatches:
            raise ValueError(
                f"{WHO}: n_minibatches {self.n_minibatches} must divide the batch "
                f"n_steps * num_envs = {self.batch_size}"
            )
        self.check_schedule(WHO, f"{self.batch_size}")

    @property
    def batch_size(self) -> int:
        """Transitions per update: n_steps * num_envs."""
        return self.n_steps * self.num_envs

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.n_minibatches

    @property
    def cycle_steps(self) -> int:
        """Env steps per cycle (one update): the batch."""
        return self.batch_size


make_config = PPOConfig.from_preset  # (preset="baselines", **PPOConfig fields) -> PPOConfig


@pytree_dataclass
class PPOHParams:
    """float32 scalars that may differ across lanes."""

    lr: jax.Array
    clip: jax.Array
    gamma: jax.Array
    lam: jax.Array
    ent_coef: jax.Array
    vf_coef: jax.Array
    max_grad_norm: jax.Array


def check_hparams(hp: PPOHParams) -> None:
    """ValueError for a concrete out-of-range value (traced values pass)."""
    inf = float("inf")
    validation.check_range(WHO, "lr", hp.lr, 0.0, inf)
    validation.check_range(WHO, "clip", hp.clip, 0.0, inf, low_open=True)
    validation.check_range(WHO, "gamma", hp.gamma, 0.0, 1.0)
    validation.check_range(WHO, "lam", hp.lam, 0.0, 1.0)
    validation.check_range(WHO, "ent_coef", hp.ent_coef, 0.0, inf)
    validation.check_range(WHO, "vf_coef", hp.vf_coef, 0.0, inf)
    validation.check_range(WHO, "max_grad_norm", hp.max_grad_norm, 0.0, inf, low_open=True)


def make_hparams(config: PPOConfig, **overrides) -> PPOHParams:
    """The preset's hyperparameters with ``overrides``, as float32 arrays (validated)."""
    hp = PPOHParams(**loop.preset_hparams(WHO, PRESETS[config.preset]["hparams"], overrides))
    check_hparams(hp)
    return hp


@pytree_dataclass
class PPOParams:
    """policy: {"mean": MLP params, "log_std": (act,)}; value: MLP params; obs_rms: observation statistics."""

    policy: Any
    value: Any
    obs_rms: normalize.RunningMeanStd


@pytree_dataclass
class PPOState:
    policy: Any
    value: Any
    opt_state: Any
    obs_rms: normalize.RunningMeanStd
    ret_rms: normalize.RunningMeanStd
    ret: jax.Array  # (E,) discounted return for reward normalisation
    env_state: Any  # batched over E envs
    obs_n: jax.Array  # (E, obs) normalised current observations
    key: jax.Array
    env_steps: jax.Array  # int32, all envs together
    updates: jax.Array  # int32
    episode_return: jax.Array  # (E,) raw return of running episodes
    curve: jax.Array  # (n_evals,)
    env_params: Any
    hparams: PPOHParams


def policy_init(key, config, obs_size, act_size):
    mean = mlp_init(key, (obs_size, *config.hidden, act_size), hidden_init=orthogonal(PPO_HIDDEN_GAIN),
                    hidden_bias_init=zeros, final_init=orthogonal(PPO_POLICY_GAIN), final_bias_init=zeros)
    return {"mean": mean, "log_std": jnp.zeros((act_size,), jnp.float32)}


def value_init(key, config, obs_size):
    return mlp_init(key, (obs_size, *config.hidden, 1), hidden_init=orthogonal(PPO_HIDDEN_GAIN),
                    hidden_bias_init=zeros, final_init=orthogonal(PPO_VALUE_GAIN), final_bias_init=zeros)


def policy_mean(params, obs):
    return mlp_apply(params["mean"], obs, activation=jnp.tanh)


def value_apply(params, obs):
    return mlp_apply(params, obs, activation=jnp.tanh)[..., 0]


def loss(config: PPOConfig, params, hp: PPOHParams, mb):
    """ppo2's loss ``pg - ent_coef * entropy + vf_coef * vf`` of one minibatch ``mb`` (obs, action, logp,
    value: the rollout's; adv, ret: GAE's; each (B, ...)) at ``params`` {"policy", "value"}; returns
    (loss, {"pg_loss", "vf_loss", "entropy", "approx_kl", "clipfrac"})."""
    mean = policy_mean(params["policy"], mb["obs"])
    log_std = params["policy"]["log_std"]
    logp = log_prob(mean, log_std, mb["action"])
    pg, info = losses.policy_loss(logp, mb["logp"], losses.normalize_advantages(mb["adv"]), hp.clip)
    v = value_apply(params["value"], mb["obs"])
    vf = losses.value_loss(v, mb["value"], mb["ret"], hp.clip, clipped=config.clip_value_loss)
    ent = entropy(log_std)
    total = pg - hp.ent_coef * ent + hp.vf_coef * vf
    return total, {"pg_loss": pg, "vf_loss": vf, "entropy": ent, **info}


def make_train(config: PPOConfig, env) -> Trainer:
    """The PPO trainer of ``config`` on ``env`` (any ``lepjax.envs`` protocol object, not wrapped)."""
    if not isinstance(config, PPOConfig):
        raise ValueError(f"{WHO}: config must be a PPOConfig (make_config), got {type(config).__name__}")
    validation.check_env(env, WHO)
    obs_size, act_size = int(env.observation_size), int(env.action_size)
    E = config.num_envs
    train_env = common.auto_reset(env)
    per_update = config.n_epochs * config.n_minibatches

    def norm(rms, obs):
        if not config.normalize_obs:
            return jnp.asarray(obs, jnp.float32)
        return normalize.normalize(rms, obs, clip=config.obs_clip)

    def optimizer(hp):
        if config.anneal_lr:
            sched = linear_schedule(hp.lr, 0.0, config.n_cycles)
            lr = lambda count: sched(count // per_update)  # noqa: E731
        else:
            lr = hp.lr
        return chain(clip_by_global_norm(hp.max_grad_norm), flatten(adam(lr, eps=config.adam_eps, eps_hat=True)))

    def act(params: PPOParams, obs):
        return jnp.clip(policy_mean(params.policy, norm(params.obs_rms, obs)), -1.0, 1.0)

    def init(key, env_params, hparams: PPOHParams) -> PPOState:
        check_hparams(hparams)
        k_pi, k_v, k_env, key = jax.random.split(key, 4)
        policy = policy_init(k_pi, config, obs_size, act_size)
        value = value_init(k_v, config, obs_size)
        obs, env_state = jax.vmap(train_env.reset, in_axes=(0, None))(jax.random.split(k_env, E), env_params)
        obs = jnp.asarray(obs, jnp.float32)
        obs_rms = normalize.init((obs_size,), normalize.PPO_RMS_EPSILON)
        if config.normalize_obs:
            obs_rms = normalize.update(obs_rms, obs)
        return PPOState(
            policy=policy, value=value, opt_state=optimizer(hparams).init({"policy": policy, "value": value}),
            obs_rms=obs_rms, ret_rms=normalize.init((), normalize.PPO_RMS_EPSILON),
            ret=jnp.zeros((E,), jnp.float32), env_state=env_state, obs_n=norm(obs_rms, obs), key=key,
            env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
            episode_return=jnp.zeros((E,), jnp.float32),
            curve=jnp.full((config.n_evals,), jnp.nan, jnp.float32), env_params=env_params, hparams=hparams,
        )

    def env_step(s: PPOState, _):
        hp = s.hparams
        key, k_act, k_env = jax.random.split(s.key, 3)
        mean = policy_mean(s.policy, s.obs_n)
        log_std = s.policy["log_std"]
        action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape, jnp.float32)
        logp = log_prob(mean, log_std, action)
        value = value_apply(s.value, s.obs_n)
        step = jax.vmap(train_env.step, in_axes=(0, 0, 0, None))
        obs2, env_state, reward, done, info = step(jax.random.split(k_env, E), s.env_state,
                                                   jnp.clip(action, -1.0, 1.0), s.env_params)
        terminated, truncated = jax.vmap(common.env_flags)(done, info)
        obs2 = jnp.asarray(obs2, jnp.float32)
        obs_rms = normalize.update(s.obs_rms, obs2) if config.normalize_obs else s.obs_rms
        obs2_n = norm(obs_rms, obs2)
        v_term = value_apply(s.value, norm(obs_rms, jnp.asarray(info["terminal_obs"], jnp.float32)))
        reward = jnp.asarray(reward, jnp.float32)
        ret, ret_rms = s.ret, s.ret_rms
        if config.normalize_reward:
            ret = ret * hp.gamma + reward
            ret_rms = normalize.update(ret_rms, ret)
            reward_n = normalize.scale(ret_rms, reward, clip=config.reward_clip)
            ret = jnp.where(done, 0.0, ret)
        else:
            reward_n = reward
        ep_ret = s.episode_return + reward
        out = {
            "obs": s.obs_n, "action": action, "logp": logp, "value": value, "reward": reward_n,
            "done": done, "terminated": terminated, "v_term": v_term,
            "ended_return": jnp.where(done, ep_ret, 0.0),
        }
        s = s.replace(obs_rms=obs_rms, ret_rms=ret_rms, ret=ret, env_state=env_state, obs_n=obs2_n, key=key,
                      env_steps=s.env_steps + E, episode_return=jnp.where(done, 0.0, ep_ret))
        return s, out

    def cycle(s: PPOState):
        """One update: ``n_steps`` steps of the ``num_envs`` envs, GAE, ``n_epochs`` passes of
        ``n_minibatches`` shuffled minibatches."""
        hp = s.hparams
        s, traj = jax.lax.scan(env_step, s, None, length=config.n_steps)  # leaves (T, E, ...)
        last_value = value_apply(s.value, s.obs_n)
        stop = traj["terminated"] if config.bootstrap_truncation else traj["done"]
        adv, ret = losses.gae(traj["reward"], traj["value"], traj["done"], stop, traj["v_term"], last_value,
                              hp.gamma, hp.lam)
        flat = lambda x: x.reshape((config.batch_size,) + x.shape[2:])  # noqa: E731
        batch = {k: flat(traj[k]) for k in ("obs", "action", "logp", "value")}
        batch["adv"], batch["ret"] = flat(adv), flat(ret)
        opt = optimizer(hp)

        def minibatch(carry, mb):
            params, opt_state = carry
            grads, info = jax.grad(functools.partial(loss, config), has_aux=True)(params, hp, mb)
            upd, opt_state = opt.update(grads, opt_state, params)
            return (apply_updates(params, upd), opt_state), info

        def epoch(carry, k):
            perm = jax.random.permutation(k, config.batch_size)
            mbs = jax.tree.map(lambda x: x[perm].reshape((config.n_minibatches, config.minibatch_size) + x.shape[1:]),
                               batch)
            return jax.lax.scan(minibatch, carry, mbs)

        key, k_epochs = jax.random.split(s.key)
        carry = ({"policy": s.policy, "value": s.value}, s.opt_state)
        (params, opt_state), info = jax.lax.scan(epoch, carry, jax.random.split(k_epochs, config.n_epochs))
        metrics = {k: jnp.mean(v) for k, v in info.items()}
        metrics.update(loop.episode_metrics(traj["ended_return"], traj["done"], s.env_steps))
        s = s.replace(policy=params["policy"], value=params["value"], opt_state=opt_state, key=key,
                      updates=s.updates + 1)
        return s, metrics

    return loop.make_trainer(config, env, WHO, init=init, cycle=cycle, params_of=params_of, act=act)


def params_of(state: PPOState) -> PPOParams:
    """The acting params of a (chunked-training) state."""
    return PPOParams(state.policy, state.value, state.obs_rms)


__all__ = ["PPOConfig", "PPOHParams", "PPOParams", "PPOState", "TrainOutput", "Trainer", "PRESETS",
           "PRESET_NAMES", "make_config", "make_hparams", "make_train", "check_hparams", "params_of",
           "policy_init", "value_init", "policy_mean", "value_apply", "log_prob", "entropy", "loss"]
