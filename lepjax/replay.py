"""Replay buffer: a preallocated ring of transitions, one per lane (vmap for many), O(1) add and sample.

The buffer is a pytree of fixed-shape arrays, sized explicitly by ``capacity`` (Baselines DDPG
``Memory(limit=int(1e6))``), so it lives inside a jitted / vmapped training loop. It holds the
transitions of ``streams`` environments stepped together (DDPG's ``num_envs``): ``add_batch`` writes
one transition of each stream, in stream order, so slot j belongs to stream ``j % streams`` and that
stream's next transition is in slot ``j + streams``; ``add`` is the one-stream case. The oldest
entries are overwritten once the ring is full; ``sample`` draws uniformly with replacement.

Each observation is stored once (issue 14: the replay is most of a lane's memory). A transition's
``next_obs`` is the observation of its stream's next slot, except where the episode was cut by its
time limit (``truncated``): that true final observation (``info["terminal_obs"]`` of
``lepjax.envs.AutoReset``, needed to bootstrap) is kept in a small per-stream ring of final
observations, ``episode_length`` apart at least. A ``terminated`` transition does not bootstrap, so
its stored ``next_obs`` is the next episode's first observation (any value gives the same target).
The newest slot of each stream has no next observation yet and is never sampled (Baselines'
``Memory.sample`` skips the newest entries too: ``randint(0, nb_entries - 2)``).

``dtype`` is the storage type of observations and actions: float32 (default) or float16, which
halves the ring (issue 14's paper preset; float16 keeps 11 significant bits: 1e-3 rad on a joint
angle of 2 rad, 5e-4 on an action in [-1, 1]). Rewards stay float32. Sampled batches are float32.
Bytes per transition: float32 103, float16 55 (170 before observations were stored once).
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax.pytree import pytree_dataclass
from lepjax.validation import positive_int

DTYPES = {"float32": jnp.float32, "float16": jnp.float16}
TERMINATED, TRUNCATED = 1, 2  # bits of ``flags``


@pytree_dataclass
class ReplayBuffer:
    """obs: (C, obs_size), action: (C, act_size), both of the storage dtype; reward: (C,) float32;
    flags: (C,) uint8 (bit 0 terminated, bit 1 truncated); final_obs: (S, K, obs_size) final
    observations of truncated episodes, per stream; final_slot: (C,) uint16 index into
    ``final_obs[j % S]`` of a truncated transition; final_pos: (S,) int32 next final-ring slot;
    pos: () int32 next slot to write (a multiple of S); size: () int32 filled slots."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    flags: jax.Array
    final_obs: jax.Array
    final_slot: jax.Array
    final_pos: jax.Array
    pos: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return self.obs.shape[-2]

    @property
    def streams(self) -> int:
        return self.final_obs.shape[-3]


@pytree_dataclass
class Transitions:
    """A batch of transitions: obs, next_obs (B, obs_size); action (B, act_size); reward,
    terminated, truncated (B,); float32 / bool."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array


def final_ring_size(capacity: int, streams: int, episode_length: int) -> int:
    """Final observations kept per stream: one per episode of at least ``episode_length`` steps in the
    stream's ``capacity // streams`` slots, plus 2 (an episode cut at each end of the window)."""
    return capacity // streams // episode_length + 2


def bytes_per_transition(obs_size: int, act_size: int, dtype: str = "float32") -> int:
    """Bytes of ring storage per transition (without the final-observation ring, < 1 % more)."""
    item = np.dtype(np.float16 if dtype == "float16" else np.float32).itemsize
    return (obs_size + act_size) * item + 4 + 1 + 2


def init(capacity: int, obs_size: int, act_size: int, *, streams: int = 1, episode_length: int = 1,
         dtype: str = "float32") -> ReplayBuffer:
    """An empty buffer of ``capacity`` transitions of ``streams`` envs (all memory allocated now).
    ``episode_length``: the fewest steps between two time-limit cuts of one stream (the env's
    episode length; 1 keeps a final observation for every slot). ``capacity`` must be a multiple of
    ``streams``."""
    c = positive_int("replay", "capacity", capacity)
    o = positive_int("replay", "obs_size", obs_size)
    a = positive_int("replay", "act_size", act_size)
    s = positive_int("replay", "streams", streams)
    length = positive_int("replay", "episode_length", episode_length)
    if dtype not in DTYPES:
        raise ValueError(f"replay: dtype must be one of {sorted(DTYPES)}, got {dtype!r}")
    if c % s:
        raise ValueError(f"replay: capacity {c} must be a multiple of streams (num_envs) {s}")
    k = final_ring_size(c, s, length)
    if k > np.iinfo(np.uint16).max:
        raise ValueError(f"replay: {k} final observations per stream do not fit uint16 slots; raise episode_length")
    dt = DTYPES[dtype]
    return ReplayBuffer(
        obs=jnp.zeros((c, o), dt), action=jnp.zeros((c, a), dt), reward=jnp.zeros((c,), jnp.float32),
        flags=jnp.zeros((c,), jnp.uint8), final_obs=jnp.zeros((s, k, o), dt),
        final_slot=jnp.zeros((c,), jnp.uint16), final_pos=jnp.zeros((s,), jnp.int32),
        pos=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32),
    )


def add(buf: ReplayBuffer, obs, action, reward, next_obs, terminated, truncated=False) -> ReplayBuffer:
    """``buf`` (one stream) with one transition written at ``buf.pos`` (overwriting the oldest once full)."""
    o, a = buf.obs.shape[-1:], buf.action.shape[-1:]
    if jnp.shape(obs) != o or jnp.shape(next_obs) != o or jnp.shape(action) != a:
        raise ValueError(
            f"replay.add: expected obs/next_obs {o} and action {a} for one transition (vmap for lanes), "
            f"got {jnp.shape(obs)}, {jnp.shape(next_obs)}, {jnp.shape(action)}")
    one = lambda x: jnp.asarray(x)[None]  # noqa: E731
    return add_batch(buf, one(obs), one(action), one(reward), one(next_obs), one(terminated), one(truncated))


def add_batch(buf: ReplayBuffer, obs, action, reward, next_obs, terminated, truncated) -> ReplayBuffer:
    """``buf`` with one transition of each of its S streams (obs, next_obs (S, obs_size); action
    (S, act_size); reward, terminated, truncated (S,)) written at ``pos, ..., pos + S - 1``."""
    c, S = buf.capacity, buf.streams
    flat = (jnp.shape(reward), jnp.shape(terminated), jnp.shape(truncated))
    if (jnp.shape(obs) != (S,) + buf.obs.shape[-1:] or jnp.shape(next_obs) != jnp.shape(obs)
            or jnp.shape(action) != (S,) + buf.action.shape[-1:] or flat != ((S,),) * 3):
        raise ValueError(
            f"replay.add_batch: expected obs/next_obs ({S}, {buf.obs.shape[-1]}), action ({S}, {buf.action.shape[-1]}) "
            f"and reward/terminated/truncated ({S},) for the buffer's {S} streams, got {jnp.shape(obs)}, "
            f"{jnp.shape(next_obs)}, {jnp.shape(action)}, {flat}")
    dt = buf.obs.dtype
    idx = buf.pos + jnp.arange(S, dtype=jnp.int32)
    term, trunc = jnp.asarray(terminated, bool), jnp.asarray(truncated, bool)
    streams = jnp.arange(S)
    k = buf.final_obs.shape[-2]
    old_final = buf.final_obs[streams, buf.final_pos]
    final = jnp.where(trunc[:, None], jnp.asarray(next_obs, jnp.float32).astype(dt), old_final)
    return ReplayBuffer(
        obs=buf.obs.at[idx].set(jnp.asarray(obs, jnp.float32).astype(dt)),
        action=buf.action.at[idx].set(jnp.asarray(action, jnp.float32).astype(dt)),
        reward=buf.reward.at[idx].set(jnp.asarray(reward, jnp.float32)),
        flags=buf.flags.at[idx].set(term.astype(jnp.uint8) * TERMINATED + trunc.astype(jnp.uint8) * TRUNCATED),
        final_obs=buf.final_obs.at[streams, buf.final_pos].set(final),
        final_slot=buf.final_slot.at[idx].set(buf.final_pos.astype(jnp.uint16)),
        final_pos=(buf.final_pos + trunc.astype(jnp.int32)) % k,
        pos=(buf.pos + S) % c,
        size=jnp.minimum(buf.size + S, c),
    )


def sample(key, buf: ReplayBuffer, batch: int) -> Transitions:
    """``batch`` transitions drawn uniformly with replacement from the filled slots that have a next
    observation (all but each stream's newest), O(batch).

    Raises ValueError if the buffer's capacity is smaller than ``batch``. Before a stream has two
    transitions it returns copies of slot 0; callers start training only after enough steps.
    """
    b = positive_int("replay", "batch", batch)
    c, S = buf.capacity, buf.streams
    if c < b:
        raise ValueError(f"replay.sample: buffer capacity {c} is smaller than the batch size {b}")
    n_valid = jnp.maximum(buf.size - S, 1)
    oldest = (buf.pos - buf.size) % c
    idx = (oldest + jax.random.randint(key, (b,), 0, n_valid)) % c
    flags = buf.flags[idx]
    trunc = (flags & TRUNCATED) != 0
    nxt = buf.obs[(idx + S) % c]
    final = buf.final_obs[idx % S, buf.final_slot[idx].astype(jnp.int32)]
    f32 = lambda x: x.astype(jnp.float32)  # noqa: E731
    return Transitions(
        obs=f32(buf.obs[idx]), action=f32(buf.action[idx]), reward=buf.reward[idx],
        next_obs=f32(jnp.where(trunc[:, None], final, nxt)), terminated=(flags & TERMINATED) != 0, truncated=trunc,
    )


__all__ = ["ReplayBuffer", "Transitions", "DTYPES", "init", "add", "add_batch", "sample", "final_ring_size",
           "bytes_per_transition"]
