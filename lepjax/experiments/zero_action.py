"""The normalised return of doing nothing (zero action, the arm held by gravity compensation alone):
the reference line of the comparison figures ("reach scores about 0.33").

    zero_action_return("reach")     # mean over ZERO_ACTION_INSTANCES instances, computed by the MJX env

It is computed once with the lepjax env (``lepjax.envs.rollout`` with a zero policy, one jitted
program per task) and cached in a small JSON file in the compilation cache folder
(``<LEPJAX_CACHE_DIR or the CLI's cache>/lepjax-zero-action.json``), keyed by task, instance count, seed
and a digest of the env's sources and MJCF files, so any change to the task or the robot recomputes it.
"""
import hashlib
import json
import os
from pathlib import Path

ZERO_ACTION_INSTANCES = 8  # ours: the reference spread is small (reach "stay": 0.30-0.49 over 24 instances)
ZERO_ACTION_SEED = 0
_ROOT = Path(__file__).resolve().parents[2]
_SOURCES = sorted((_ROOT / "lepjax" / "envs").glob("*.py")) + sorted((_ROOT / "robots" / "kuka_lwr").glob("*.xml"))


def env_digest() -> str:
    """sha1 (12 hex) of the env's Python sources and MJCF files: what the zero-action return depends on."""
    h = hashlib.sha1()
    for p in _SOURCES:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def cache_path() -> Path:
    from lepjax import _config

    return Path(os.environ.get("LEPJAX_CACHE_DIR") or _config.DEFAULT_CLI_CACHE) / "lepjax-zero-action.json"


def compute_zero_action_return(task: str, instances: int = ZERO_ACTION_INSTANCES, seed: int = ZERO_ACTION_SEED) -> float:
    """Mean normalised return (return / episode length) of the zero action on ``instances`` random
    instances of ``task``, computed now with the MJX env."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from lepjax.envs import make
    from lepjax.envs.rollout import rollout

    env = make(task)
    zero = jnp.zeros(env.action_size, jnp.float32)

    def one(key):
        k_params, k_roll = jax.random.split(key)
        out = rollout(env, lambda ps, o, s, p, t: (zero, ps), k_roll, env.sample_params(k_params))
        return jnp.sum(out["reward"]) / env.episode_length

    keys = jax.random.split(jax.random.PRNGKey(seed), instances)
    return float(np.mean(jax.jit(jax.vmap(one))(keys)))


def zero_action_return(task: str, instances: int = ZERO_ACTION_INSTANCES, seed: int = ZERO_ACTION_SEED) -> float:
    """``compute_zero_action_return``, from the cache file when it holds this task, size and env digest."""
    from lepjax.io import atomic_write_text

    key = f"{task}|{instances}|{seed}|{env_digest()}"
    path = cache_path()
    try:
        cache = json.loads(path.read_text())
    except (OSError, ValueError):  # missing or damaged: it is only a cache, recomputed and rewritten
        cache = {}
    if key not in cache:
        cache[key] = compute_zero_action_return(task, instances, seed)
        try:
            atomic_write_text(path, json.dumps(cache, indent=1, sort_keys=True))
        except OSError:
            pass  # an unwritable cache folder only costs the computation next time
    return float(cache[key])


__all__ = ["zero_action_return", "compute_zero_action_return", "env_digest", "cache_path", "ZERO_ACTION_INSTANCES"]
