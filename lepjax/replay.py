"""Replay buffer: a preallocated ring of transitions, one per lane (vmap for many), O(1) add and sample.

The buffer is a pytree of fixed-shape arrays, sized explicitly by ``capacity`` (Baselines DDPG
``Memory(limit=int(1e6))``), so it lives inside a jitted / vmapped training loop. ``add`` writes one
transition at ``pos`` and advances it modulo the capacity (the oldest entry is overwritten once
full), ``add_batch`` writes several in order; ``sample`` draws indices uniformly with replacement
from the filled entries ``[0, size)``.

A transition stores ``terminated`` (a true terminal state: no bootstrapping) separately from
``truncated`` (a time limit: the target still bootstraps from ``next_obs``). ``next_obs`` must be the
true final observation of an ended episode (``info["terminal_obs"]`` of ``lepjax.envs.AutoReset``),
not the first observation of the next one.

Baselines' ``Memory.sample`` draws ``randint(0, nb_entries - 2)`` (never the newest entry, an
off-by-one); here every filled entry has the same probability 1 / size.
"""
import jax
import jax.numpy as jnp

from lepjax.pytree import pytree_dataclass
from lepjax.validation import positive_int


@pytree_dataclass
class ReplayBuffer:
    """obs, next_obs: (C, obs_size) float32; action: (C, act_size) float32; reward: (C,) float32;
    terminated, truncated: (C,) bool; pos: () int32, next slot to write; size: () int32, filled entries."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    pos: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return self.obs.shape[-2]


@pytree_dataclass
class Transitions:
    """A batch of transitions: obs, next_obs (B, obs_size); action (B, act_size); reward,
    terminated, truncated (B,)."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array


def init(capacity: int, obs_size: int, act_size: int) -> ReplayBuffer:
    """An empty buffer of ``capacity`` transitions (all memory allocated now)."""
    c = positive_int("replay", "capacity", capacity)
    o = positive_int("replay", "obs_size", obs_size)
    a = positive_int("replay", "act_size", act_size)
    f32 = jnp.float32
    return ReplayBuffer(
        obs=jnp.zeros((c, o), f32), action=jnp.zeros((c, a), f32), reward=jnp.zeros((c,), f32),
        next_obs=jnp.zeros((c, o), f32), terminated=jnp.zeros((c,), bool), truncated=jnp.zeros((c,), bool),
        pos=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32),
    )


def add(buf: ReplayBuffer, obs, action, reward, next_obs, terminated, truncated=False) -> ReplayBuffer:
    """``buf`` with one transition written at ``buf.pos`` (overwriting the oldest once full)."""
    obs = jnp.asarray(obs, jnp.float32)
    action = jnp.asarray(action, jnp.float32)
    next_obs = jnp.asarray(next_obs, jnp.float32)
    if obs.shape != buf.obs.shape[-1:] or next_obs.shape != obs.shape or action.shape != buf.action.shape[-1:]:
        raise ValueError(
            f"replay.add: expected obs/next_obs {buf.obs.shape[-1:]} and action {buf.action.shape[-1:]} "
            f"for one transition (vmap for lanes), got {obs.shape}, {next_obs.shape}, {action.shape}"
        )
    return _written(buf, buf.pos, 1, obs, action, reward, next_obs, terminated, truncated)


def add_batch(buf: ReplayBuffer, obs, action, reward, next_obs, terminated, truncated) -> ReplayBuffer:
    """``buf`` with ``n`` transitions (obs, next_obs (n, obs_size); action (n, act_size); reward,
    terminated, truncated (n,)) written at ``pos, ..., pos + n - 1`` (mod capacity), in order: the
    same buffer as ``n`` calls of ``add``. Needs ``n <= capacity``."""
    c = buf.capacity
    obs = jnp.asarray(obs, jnp.float32)
    action = jnp.asarray(action, jnp.float32)
    next_obs = jnp.asarray(next_obs, jnp.float32)
    n = obs.shape[0] if obs.ndim == 2 else -1
    flat = (jnp.shape(reward), jnp.shape(terminated), jnp.shape(truncated))
    if (obs.shape[1:] != buf.obs.shape[-1:] or next_obs.shape != obs.shape
            or action.shape != (n,) + buf.action.shape[-1:] or flat != ((n,),) * 3):
        raise ValueError(
            f"replay.add_batch: expected obs/next_obs (n, {buf.obs.shape[-1]}), action (n, {buf.action.shape[-1]}) "
            f"and reward/terminated/truncated (n,), got {obs.shape}, {next_obs.shape}, {action.shape}, {flat}"
        )
    if n > c:
        raise ValueError(f"replay.add_batch: {n} transitions do not fit a buffer of capacity {c}")
    idx = (buf.pos + jnp.arange(n, dtype=jnp.int32)) % c
    return _written(buf, idx, n, obs, action, reward, next_obs, terminated, truncated)


def _written(buf, idx, n, obs, action, reward, next_obs, terminated, truncated) -> ReplayBuffer:
    """``buf`` with the transition(s) set at ``idx`` (a slot, or an (n,) array of slots), pos and
    size advanced by ``n``."""
    c = buf.capacity
    return ReplayBuffer(
        obs=buf.obs.at[idx].set(obs),
        action=buf.action.at[idx].set(action),
        reward=buf.reward.at[idx].set(jnp.asarray(reward, jnp.float32)),
        next_obs=buf.next_obs.at[idx].set(next_obs),
        terminated=buf.terminated.at[idx].set(jnp.asarray(terminated, bool)),
        truncated=buf.truncated.at[idx].set(jnp.asarray(truncated, bool)),
        pos=(buf.pos + n) % c,
        size=jnp.minimum(buf.size + n, c),
    )


def sample(key, buf: ReplayBuffer, batch: int) -> Transitions:
    """``batch`` transitions drawn uniformly with replacement from the filled entries (O(batch)).

    Raises ValueError if the buffer's capacity is smaller than ``batch``. On an empty buffer it
    returns copies of slot 0 (zeros); callers start training only after enough steps.
    """
    b = positive_int("replay", "batch", batch)
    if buf.capacity < b:
        raise ValueError(f"replay.sample: buffer capacity {buf.capacity} is smaller than the batch size {b}")
    idx = jax.random.randint(key, (b,), 0, jnp.maximum(buf.size, 1))
    return Transitions(
        obs=buf.obs[idx], action=buf.action[idx], reward=buf.reward[idx], next_obs=buf.next_obs[idx],
        terminated=buf.terminated[idx], truncated=buf.truncated[idx],
    )


__all__ = ["ReplayBuffer", "Transitions", "init", "add", "add_batch", "sample"]
