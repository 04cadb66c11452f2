"""The point-mass world of the paper's Sec. II-A: a point moving in the plane at fixed speed; the
action chooses its heading. A task instance is a start A and a goal B (``PointMassParams``).

Observation (2,): position [m]. Action (1,) in [-1, 1]: heading angle pi * a [rad].
Reward: k(|p - B| / POINTMASS_REWARD_SCALE), k(x) = 1 - tanh(x), as in the KUKA tasks.
"""
import jax
import jax.numpy as jnp
import numpy as np

from lepjax.envs.base import check_action, concrete
from lepjax.pytree import pytree_dataclass

# All ours (the paper gives no numbers for this toy).
POINTMASS_SPEED = 0.05  # m per step
POINTMASS_EPISODE = 40  # steps; start-goal distances are at most POINTMASS_MAX_DIST = 1.5 m (30 steps)
POINTMASS_ARENA = 1.0  # start and goal lie in [-1, 1]^2
POINTMASS_MIN_DIST, POINTMASS_MAX_DIST = 0.5, 1.5  # m, start-goal distance of sampled instances
POINTMASS_REWARD_SCALE = 0.2  # m


@pytree_dataclass
class PointMassParams:
    """start: (2,) m; goal: (2,) m."""

    start: jax.Array
    goal: jax.Array


@pytree_dataclass
class PointMassState:
    pos: jax.Array
    t: jax.Array


class PointMassEnv:
    name = "pointmass"
    observation_size = 2
    action_size = 1
    episode_length = POINTMASS_EPISODE
    speed = POINTMASS_SPEED

    def __repr__(self):
        return "PointMassEnv()"

    def sample_params(self, key):
        """Start uniform in the arena; goal at a uniform heading and distance in [MIN, MAX], kept inside."""
        k1, k2, k3 = jax.random.split(key, 3)
        start = jax.random.uniform(k1, (2,), minval=-POINTMASS_ARENA, maxval=POINTMASS_ARENA)
        ang = jax.random.uniform(k2, (), minval=-jnp.pi, maxval=jnp.pi)
        dist = jax.random.uniform(k3, (), minval=POINTMASS_MIN_DIST, maxval=POINTMASS_MAX_DIST)
        goal = jnp.clip(start + dist * jnp.array([jnp.cos(ang), jnp.sin(ang)]), -POINTMASS_ARENA, POINTMASS_ARENA)
        return PointMassParams(start, goal)

    def validate_params(self, params):
        for name in ("start", "goal"):
            v = concrete(getattr(params, name))
            if v is None:
                return
            if v.shape[-1:] != (2,) or not np.all(np.isfinite(v)):
                raise ValueError(f"pointmass: PointMassParams.{name} must be finite with trailing shape (2,), got {v}")
            if np.any(np.abs(v) > POINTMASS_ARENA + 1e-6):
                raise ValueError(f"pointmass: PointMassParams.{name} outside the arena [-1, 1]^2: {v}")

    def reset(self, key, params):
        self.validate_params(params)
        s = PointMassState(jnp.asarray(params.start, jnp.float32), jnp.zeros((), jnp.int32))
        return s.pos, s

    def step(self, key, state, action, params):
        del key
        check_action(action, 1, self.name)
        heading = jnp.pi * jnp.clip(action[0], -1.0, 1.0)
        pos = state.pos + self.speed * jnp.array([jnp.cos(heading), jnp.sin(heading)])
        s = PointMassState(pos, state.t + 1)
        dist = jnp.linalg.norm(pos - params.goal)
        r = (1.0 - jnp.tanh(dist / POINTMASS_REWARD_SCALE)).astype(jnp.float32)
        truncated = s.t >= self.episode_length
        info = {"terminated": jnp.array(False), "truncated": truncated, "dist": dist}
        return pos, s, r, truncated, info


def pointmass_expert(obs, params):
    """The optimal policy: head straight for the goal (action (1,) = heading / pi)."""
    d = params.goal - obs
    return jnp.arctan2(d[1], d[0])[None] / jnp.pi
