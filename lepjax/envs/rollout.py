"""Roll a policy out for one episode inside one program (``lax.scan``); single example, vmap for batches."""
import jax
import jax.numpy as jnp

from lepjax.pytree import varying_with


def rollout(env, policy, key, params, policy_state=None, length=None):
    """Run ``policy`` on ``env`` for ``length`` (default ``env.episode_length``) control steps.

    policy(policy_state, obs, env_state, params, t) -> (action, policy_state). Returns a dict of
    per-step arrays with a leading time axis T: ``obs`` (T+1, obs_size: includes the reset obs),
    ``action`` (T, act), ``reward`` (T,), ``done`` (T,), and the env's ``info`` entries (T, ...).
    The episode ends at the first ``done`` (terminated, or truncated at the instance's own length,
    which in the multi-task KUKA env can be shorter than ``length``): the env keeps stepping, but
    later steps are marked by ``alive`` (T,) = False and their ``reward`` is 0.
    """
    length = env.episode_length if length is None else length
    k_reset, k_steps = jax.random.split(key)
    obs0, s0 = env.reset(k_reset, params)

    def body(carry, inp):
        obs, s, ps, alive = carry
        k, t = inp
        action, ps = policy(ps, obs, s, params, t)
        obs2, s2, r, done, info = env.step(k, s, action, params)
        out = {"action": action, "reward": r * alive, "done": done, "alive": alive, "info": info, "obs": obs2}
        return (obs2, s2, ps, alive & ~done), out

    keys = jax.random.split(k_steps, length)
    carry = varying_with((obs0, s0, policy_state, jnp.array(True)), key)  # batched at once under vmap
    _, out = jax.lax.scan(body, carry, (keys, jnp.arange(length)))
    out["obs"] = jnp.concatenate([obs0[None], out["obs"]], axis=0)
    info = out.pop("info")
    out.update(info)
    return out
