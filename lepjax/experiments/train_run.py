"""``lepjax train``: lanes (seeds x task instances) of one agent on one task, and the run directory it
writes (``params.npz``: the final acting params of every lane; ``curves.json``: noise-free normalised
returns on the evaluation grid, with the run's metadata). ``load_run`` reads such a directory back
(``lepjax render --run``).

    setup = make_setup(TrainArgs(agent="ddpg", task="reach", lanes=4, steps=20_000, eval_every=10_000))
    result = train(setup, out_dir)                        # checks out_dir first, then trains
    env, act, params, instances, meta = load_run(out_dir)  # act(params_of_one_lane, obs) -> action
"""
import dataclasses
import json
import re
import time
from pathlib import Path

import numpy as np

from lepjax.errors import UserError

DDPG_MAX_REPLAY = 1_000_000  # transitions: the replay holds min(steps, this) (the paper's 1e6, Baselines' default)
# Config fields of the agents -> the ``lepjax train`` flag that sets them (messages name the flag).
FLAG_OF_FIELD = {"total_steps": "--steps", "eval_every": "--eval-every", "eval_episodes": "--eval-episodes",
                 "num_envs": "--num-envs", "replay_capacity": "the replay size min(--steps, 1000000)"}


@dataclasses.dataclass(frozen=True)
class TrainArgs:
    """What ``lepjax train`` takes (its flags, same names)."""

    agent: str = "ddpg"
    task: str = "reach"
    noise: str = "gaussian"
    sigma: float = 0.2
    lanes: int = 2
    steps: int = 51_200
    eval_every: int = 51_200
    eval_episodes: int = 2
    num_envs: int = 1
    seed: int = 0
    instance_seed: int = 0


def _in_flag_names(agent: str, msg: str) -> str:
    """An agent config error with its field names replaced by the flags that set them."""
    msg = re.sub(rf"^{agent}: ", "", msg)
    for field, flag in FLAG_OF_FIELD.items():
        if agent == "ppo" and field == "num_envs":  # PPO's envs per lane are not a train flag
            continue
        msg = re.sub(rf"\b{field}\b", flag, msg)
    return msg


def agent_config(a: TrainArgs):
    """(agent module, config, hparams) for ``a``; UserError naming the flags if they do not fit together."""
    from lepjax.agents import ddpg, ppo

    kw = dict(total_steps=a.steps, eval_every=a.eval_every, eval_episodes=a.eval_episodes)
    if a.steps % a.eval_every:
        raise UserError(f"--steps {a.steps} must be a multiple of --eval-every {a.eval_every} "
                        f"(e.g. --eval-every {a.steps} for one evaluation at the end)")
    try:
        if a.agent == "ppo":
            cfg = ppo.make_config("baselines", **kw)
            return ppo, cfg, ppo.make_hparams(cfg)
        cfg = ddpg.make_config("baselines", exploration=a.noise, replay_capacity=min(a.steps, DDPG_MAX_REPLAY),
                               num_envs=a.num_envs, **kw)
        noise = None if a.noise == "param_noise" else {"sigma": a.sigma}
        return ddpg, cfg, ddpg.make_hparams(cfg, noise=noise)
    except ValueError as e:
        raise UserError(f"--agent {a.agent}: {_in_flag_names(a.agent, str(e))}") from None


@dataclasses.dataclass
class Setup:
    args: TrainArgs
    env: object
    agent: object  # lepjax.agents.ddpg or .ppo
    config: object
    trainer: object
    keys: object  # (lanes,) typed keys
    instances: object  # TaskParams with a leading lanes axis
    hparams: object  # hparams broadcast to (lanes,)


def make_setup(a: TrainArgs) -> Setup:
    """Everything ``train`` needs (no compilation yet)."""
    import jax

    from lepjax import envs

    agent, cfg, hp = agent_config(a)
    env = envs.make(a.task)
    trainer = agent.make_train(cfg, env)
    inst = jax.vmap(env.sample_params)(jax.random.split(jax.random.key(a.instance_seed), a.lanes))
    keys = jax.random.split(jax.random.key(a.seed), a.lanes)
    hps = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (a.lanes,) + np.shape(x)), hp)
    return Setup(a, env, agent, cfg, trainer, keys, inst, hps)


def train(setup: Setup, out_dir, meta: dict, progress=None) -> dict:
    """Train every lane, write ``params.npz`` and ``curves.json`` into ``out_dir``. ``meta``: the run
    metadata (``lepjax.io.run_metadata``). ``progress``: a ``lepjax.runtime.progress.Progress``.
    Returns {"final": per-lane final normalised return, "seconds": training wall time}."""
    import jax

    from lepjax.runtime import sharding
    from lepjax.runtime.programs import compiler_options
    from lepjax.agents import common
    from lepjax.io import atomic_write_text
    from lepjax.runtime.progress import Progress

    progress = progress or Progress(enabled=False)
    a, cfg, trainer = setup.args, setup.config, setup.trainer
    name = f"{a.agent} {a.task} ({a.lanes} lanes)"
    init = sharding.lane_parallel(trainer.init, keep_padded=True)
    chunk = sharding.lane_parallel(trainer.train_chunk, static_argnums=1, donate_argnums=0, keep_padded=True)
    t0 = time.time()
    with progress.compile_step(f"{name}: init program, then initialising", left=1):
        state = jax.block_until_ready(init(setup.keys, setup.instances, setup.hparams))
    with progress.compile_step(f"{name}: training-chunk program ({cfg.cycles_per_eval} cycles per chunk)"):
        run_chunk = chunk.jitted.lower(state, cfg.cycles_per_eval).compile(  # state: padded and placed
            compiler_options=compiler_options(jax.default_backend()))
    for _ in progress.training(name, cfg.n_evals):
        state, _m = jax.block_until_ready(run_chunk(state))  # the bar moves when a chunk is done, not dispatched
    state = sharding.unpad(state, a.lanes)
    curve = np.asarray(state.curve) / setup.env.episode_length
    seconds = time.time() - t0
    out = Path(out_dir)
    common.save_state(out / "params.npz", setup.agent.params_of(state))
    atomic_write_text(out / "curves.json", json.dumps({"meta": {**meta, "seconds": seconds},
                                                       "eval_steps": np.asarray(trainer.eval_steps).tolist(),
                                                       "curve_normalised": curve.tolist()}, indent=1))
    return {"final": curve[:, -1], "seconds": seconds}


def load_run(run_dir):
    """A ``lepjax train`` run directory read back: (env, act, params, instances, meta); ``act(params,
    obs)`` is the lane's deterministic policy, ``params`` the stacked params of all lanes (index a
    lane with ``jax.tree.map(lambda x: x[k], params)``). UserError if the directory is not one."""
    import jax

    from lepjax.agents import common
    from lepjax.io import load_npz, read_json

    run_dir = Path(run_dir)
    fix = "give the --out folder of a finished `lepjax train` run (it writes curves.json and params.npz)"
    if not (run_dir / "curves.json").exists():
        raise UserError(f"--run {run_dir}: no curves.json there; {fix}")
    doc = read_json(run_dir / "curves.json", "train record", "rerun the lepjax train command that wrote it")
    fields = {f.name for f in dataclasses.fields(TrainArgs)}
    try:
        a = TrainArgs(**{k: v for k, v in doc["meta"]["config"].items() if k in fields})
    except (KeyError, TypeError):
        raise UserError(f"--run {run_dir}: curves.json has no train config; {fix}") from None
    setup = make_setup(a)
    like = setup.agent.params_of(jax.eval_shape(jax.vmap(setup.trainer.init), setup.keys, setup.instances,
                                                setup.hparams))
    path = run_dir / "params.npz"
    if not path.exists():
        raise UserError(f"--run {run_dir}: no params.npz there; {fix}")
    load_npz(path, "params", "rerun the lepjax train command that wrote it")  # names a damaged file
    try:
        params = common.load_state(path, like)
    except ValueError as e:
        raise UserError(f"params {path} do not fit the run's config ({e}); rerun the lepjax train command") from None
    return setup.env, setup.trainer.act, params, setup.instances, doc["meta"]


__all__ = ["TrainArgs", "Setup", "agent_config", "make_setup", "train", "load_run", "FLAG_OF_FIELD"]
