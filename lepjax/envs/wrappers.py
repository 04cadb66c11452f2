"""Environment wrappers that keep the functional protocol of ``lepjax.envs.base``."""
import jax
import jax.numpy as jnp


class AutoReset:
    """Reset automatically when an episode ends (terminated or truncated).

    The fresh start state is drawn with a key split from the step key, so it is a new draw every
    episode. The observation returned at the end of an episode is the *first observation of the new
    episode*; the true final observation survives as ``info["terminal_obs"]`` (use it to bootstrap
    values on truncation). ``info["terminated"]`` / ``info["truncated"]`` are those of the ended episode.
    """

    def __init__(self, env):
        self.env = env
        for name in ("observation_size", "action_size", "episode_length"):
            setattr(self, name, getattr(env, name))
        self.name = getattr(env, "name", type(env).__name__)

    def __getattr__(self, name):
        return getattr(self.env, name)

    def sample_params(self, key):
        return self.env.sample_params(key)

    def reset(self, key, params):
        return self.env.reset(key, params)

    def step(self, key, state, action, params):
        k_step, k_reset = jax.random.split(key)
        obs, s, r, done, info = self.env.step(k_step, state, action, params)
        obs_r, s_r = self.env.reset(k_reset, params)
        info = dict(info, terminal_obs=obs)
        pick = lambda a, b: jnp.where(done, a, b)
        s = jax.tree.map(pick, s_r, s)
        return pick(obs_r, obs), s, r, done, info
