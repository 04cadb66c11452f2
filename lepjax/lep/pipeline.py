"""The continuous-learning pipeline (paper Sec. II-C and V-C; SPEC.md section 5), as resumable stages.

    PPO on N task-1 instances -> their noise-free trajectories -> LEP1
    -> DDPG + LEP1 on N task-2 and N task-3 instances -> their noise-free trajectories -> LEP2
    (-> DDPG + LEP2 on task 4, which is not part of this pipeline: LEP2 is "ready for task 4").

  cfg = pipeline.preset("tiny")                        # "tiny" (CPU test), "quick" (CPU), "paper"
  result = pipeline.run_pipeline(cfg, "runs/continual")  # skips stages whose outputs exist
  print(pipeline.stage_table(result))
  lep2 = lep.load_lep(result.path("lep2", "lep.npz"), env=envs.make("circle_force"))

Stages (``STAGES``), each writing into ``out_dir/<stage>/``; what each one reads is ``INPUTS``:

  ppo_reach          PPO (``baselines`` ppo2 preset) lanes on N reach instances x S seeds, one program
                     (``jit(vmap(train_chunk))``, chunked for progress): instances.npz, params.npz
                     (stacked final ``PPOParams``, ``common.save_state``), curves.npz (noise-free curves,
                     raw and normalised by the episode length, final value, solved flags, per-period
                     training metrics).
  traj_reach         ``rollout_episodes`` noise-free episodes of every PPO policy; the policies that
                     count (below) -> dataset.npz (``TrajectoryDataset``, source "ppo:reach").
  lep1               LEP trained on traj_reach (held-out split by trajectory, val NLL curve): lep.npz
                     (``save_lep``; data summary = the dataset's provenance + training summary),
                     history.npz.
  ddpg_lep1_force    DDPG (``baselines`` preset) + LEP1 exploration (``make_lep_noise``, the LEP params
  ddpg_lep1_circle   in the hparams, scale ``lep_scale``) on N force / N circle instances x S seeds:
                     the same files as ppo_reach.
  traj_force_circle  noise-free rollouts of the DDPG policies that count, of both tasks, concatenated
                     (sources "ddpg+lep1:force" and "ddpg+lep1:circle") -> dataset.npz.
  lep2               LEP trained on exactly that data (the paper: "a combination of data from Task 2
                     and Task 3"; no task-1 data, trained from scratch) -> lep.npz, checked to load
                     against ``envs.make("circle_force")``.

Which trajectories count: the paper trains the LEP on "policies that solved earlier tasks". A policy
(one lane) solved its instance iff its final noise-free evaluation, normalised by the episode length,
is >= ``envs.threshold(task)``. With ``solved_only`` only solved policies count; if fewer than
``min_policies`` solved, ``fallback_unsolved`` takes the ``min_policies`` best by final return instead
(the solved ones among them; so tiny runs still yield an LEP), else the stage stops with
``NotEnoughSolved`` (the training stage's outputs stay: rerun with other settings). Every dataset and
done.json records how many policies solved, how many were used and whether the fallback was taken.

Resume rule. Each stage writes its outputs atomically and its ``done.json`` LAST (its config, timings,
counts, a fresh ``run_id``, the ``run_id`` of every input stage, ``lepjax.io.run_metadata``). A stage
is skipped iff its done.json exists, its ``inputs`` are the run_ids of the input stages' current
done.json files, and its recorded config equals the current one (``stage_config``: only the fields
the stage uses). So a stage reruns iff its done.json is missing (never written, deleted, or the stage
was interrupted), an input stage reran (now or in an earlier, interrupted invocation: every stage
downstream of a rerun reruns, and only those), it is named in ``redo``, or its config changed and
``force`` is set. A changed config without ``force`` (of a stage that would otherwise be skipped)
raises ``StageConfigError`` before any stage runs (``plan`` is checked first). A rerun first deletes
the stage's done.json, then the rest of its folder. ``plan(config, out_dir)`` tells what would run.

Compilation. The MJX programs (PPO / DDPG training, the trajectory rollouts) of every stage that will
run are traced (one background thread) and compiled (``COMPILE_WORKERS`` more) from the start
(``precompile``), overlapping with each other and with the earlier stages; a stage's ``compile_s``
is the time it still waited.
They are cached in-process (``_PROGRAMS``) by everything that shapes them, so a stage rerun in the
same process (e.g. after a deleted done.json) does not recompile; the LEP params are an argument of
the DDPG program, so a new LEP1 reuses it too.

Numbers: the paper gives 100 instances per task and no other sizes; every other ``paper`` preset
value is ours (``PAPER_*`` constants below).
"""
import concurrent.futures
import dataclasses
import functools
import json
import math
import shutil
import threading
import time
import uuid
import warnings
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lepjax import envs, normalize, sharding
from lepjax.agents import common, ddpg, ppo
from lepjax.io import atomic_write_bytes, atomic_write_text, run_metadata
from lepjax.lep.dataset import TrajectoryDataset, concat
from lepjax.lep.io import check_compatible, load_lep, save_lep
from lepjax.lep.model import DEFAULT_HIDDEN, LOG_STD_MIN, LEPConfig, init_model
from lepjax.lep.process import make_lep_noise
from lepjax.lep.train import LEPTrainConfig, summarize, train_lep

FORMAT = "lepjax.lep.pipeline.stage/1"

STAGES = ("ppo_reach", "traj_reach", "lep1", "ddpg_lep1_force", "ddpg_lep1_circle", "traj_force_circle", "lep2")
INPUTS = {
    "ppo_reach": (),
    "traj_reach": ("ppo_reach",),
    "lep1": ("traj_reach",),
    "ddpg_lep1_force": ("lep1",),
    "ddpg_lep1_circle": ("lep1",),
    "traj_force_circle": ("ddpg_lep1_force", "ddpg_lep1_circle"),
    "lep2": ("traj_force_circle",),
}
TRAIN_STAGES = {"ppo_reach": ("ppo", "reach"), "ddpg_lep1_force": ("ddpg", "force"),
                "ddpg_lep1_circle": ("ddpg", "circle")}
SOURCE = {"ppo_reach": "ppo:reach", "ddpg_lep1_force": "ddpg+lep1:force", "ddpg_lep1_circle": "ddpg+lep1:circle"}
TASK_SALT = {"reach": 1, "force": 2, "circle": 3, "circle_force": 4}  # instance keys: fold_in(instance_seed, salt)

# --------------------------------------------------------------------------- paper-scale numbers
PAPER_INSTANCES = 100
"""Task instances (= policies) per task: the paper's "100 policies" (Sec. V-A, V-C)."""
PAPER_PPO_STEPS = 1_024_000
"""Env steps per PPO lane on task 1 (ours: the paper gives none; 500 ppo2 updates of 2048, ~1M as in
Baselines' MuJoCo runs and the repo's default ``PPOConfig.total_steps``)."""
PAPER_DDPG_STEPS = 1_024_000
"""Env steps per DDPG + LEP1 lane on tasks 2 and 3 (ours; Baselines' 1M, ``DDPGConfig.total_steps``)."""
PAPER_EVAL_EVERY = 51_200
"""Env steps between curve points (ours; the PPO / DDPG grid shared in ``lepjax.agents``)."""
PAPER_EVAL_EPISODES = 10
"""Noise-free episodes per curve point (ours; ``DDPGConfig.eval_episodes``)."""
PAPER_ROLLOUT_EPISODES = 10
"""Noise-free episodes collected per counted policy for the LEP data (ours; the start state is
randomised, so episodes differ)."""
PAPER_MIN_POLICIES = 10
"""Fewest solved policies per task to build an LEP from (ours); fewer is an error unless
``fallback_unsolved``."""
PAPER_LEP_H = 25
"""LEP window / reset length (ours: the middle of the spec's grid {10, 25, 50, 100})."""
PAPER_LEP_HIDDEN = DEFAULT_HIDDEN
"""LSTM units (ours, ``lepjax.lep.model.DEFAULT_HIDDEN``)."""
PAPER_LEP_STEPS = 20_000
"""LEP gradient steps (ours), batches of ``LEPTrainConfig.batch_size`` windows."""


CPU_FAST_COMPILE = {"xla_backend_optimization_level": 0}
"""XLA:CPU options for test-size runs (ours). Measured on this repo's 2-core CPU: the tiny PPO
program (init + 2 updates) compiled in 23 s instead of 41 s; its run got slower (0.58 s against
0.24 s with the expensive LLVM passes off, the closest variant timed); curves agreed to ~1e-6."""


class StageConfigError(ValueError):
    """A stage's done.json was written with another config (and ``force`` was not given)."""


class NotEnoughSolved(RuntimeError):
    """Fewer than ``min_policies`` policies solved their instance and ``fallback_unsolved`` is off."""


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """All settings of a pipeline run. ``preset`` is a label only (never compared). Build with
    ``preset(name, **overrides)``; validated on construction (the agent configs are built once)."""

    preset: str = "custom"
    instances: int = PAPER_INSTANCES  # task instances per task (paper: 100)
    seeds_per_instance: int = 1  # lanes per task = instances * seeds_per_instance (one policy each)
    seed: int = 0  # base seed of networks, exploration, rollouts, LEP training
    instance_seed: int = 0  # base seed of the task instances
    # PPO on task 1 (Baselines ppo2 preset otherwise)
    ppo_steps: int = PAPER_PPO_STEPS
    ppo_n_steps: int = 2048
    ppo_minibatches: int = 32
    ppo_epochs: int = 10
    ppo_num_envs: int = 1  # envs per lane (PPOConfig.num_envs; an update is ppo_n_steps x this; Baselines: 1)
    ppo_eval_every: int = PAPER_EVAL_EVERY
    # DDPG + LEP1 on tasks 2 and 3 (Baselines DDPG preset otherwise)
    ddpg_steps: int = PAPER_DDPG_STEPS
    ddpg_eval_every: int = PAPER_EVAL_EVERY
    ddpg_rollout_steps: int = 100
    ddpg_train_steps: int = 50
    ddpg_num_envs: int = 1  # envs per lane (DDPGConfig.num_envs; Baselines: 1)
    ddpg_batch_size: int = 64
    ddpg_replay: int = 1_000_000  # capped at ddpg_steps (a bigger ring is never filled)
    lep_scale: float = 1.0  # the paper adds raw LEP samples
    eval_episodes: int = PAPER_EVAL_EPISODES
    chunk_evals: int = 1  # curve points per jitted chunk (progress granularity); divides n_evals
    # which trajectories count
    rollout_episodes: int = PAPER_ROLLOUT_EPISODES
    solved_only: bool = True
    min_policies: int = PAPER_MIN_POLICIES
    fallback_unsolved: bool = False
    # LEP (both LEP1 and LEP2)
    lep_h: int = PAPER_LEP_H
    lep_hidden: int = PAPER_LEP_HIDDEN
    lep_steps: int = PAPER_LEP_STEPS
    lep_eval_every: int = 500
    lep_batch: int = 64
    lep_lr: float = 1e-3
    lep_val_frac: float = 0.1
    lep_val_windows: int = 1024

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.type is int or f.type == "int":
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                    raise ValueError(f"PipelineConfig: {f.name} must be an int, got {v!r}")
                if f.name not in ("seed", "instance_seed") and v < 1:
                    raise ValueError(f"PipelineConfig: {f.name} must be >= 1, got {v!r}")
                object.__setattr__(self, f.name, int(v))
            elif f.type is bool or f.type == "bool":
                if not isinstance(v, bool):
                    raise ValueError(f"PipelineConfig: {f.name} must be a bool, got {v!r}")
            elif f.type is float or f.type == "float":
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                    raise ValueError(f"PipelineConfig: {f.name} must be a finite number >= 0, got {v!r}")
                object.__setattr__(self, f.name, float(v))
        if not 0.0 < self.lep_val_frac < 1.0:
            raise ValueError(f"PipelineConfig: lep_val_frac must lie in (0, 1), got {self.lep_val_frac}")
        if self.lep_lr <= 0:
            raise ValueError(f"PipelineConfig: lep_lr must be > 0, got {self.lep_lr}")
        if self.min_policies > self.lanes:
            raise ValueError(f"PipelineConfig: min_policies {self.min_policies} exceeds the {self.lanes} lanes per task")
        if self.min_policies * self.rollout_episodes < 2:
            raise ValueError("PipelineConfig: min_policies * rollout_episodes must be >= 2 (LEP held-out split)")
        pc, dc = self.ppo_config(), self.ddpg_config("gaussian")  # validates the agents' divisibility rules
        for who, c in (("ppo", pc), ("ddpg", dc)):
            if c.n_evals % self.chunk_evals:
                raise ValueError(f"PipelineConfig: chunk_evals {self.chunk_evals} must divide the {who} "
                                 f"curve points ({c.n_evals})")
        self.lep_train_config()

    @property
    def lanes(self) -> int:
        return self.instances * self.seeds_per_instance

    def ppo_config(self) -> ppo.PPOConfig:
        return ppo.make_config("baselines", n_steps=self.ppo_n_steps, num_envs=self.ppo_num_envs,
                               n_minibatches=self.ppo_minibatches, n_epochs=self.ppo_epochs, total_steps=self.ppo_steps, eval_every=self.ppo_eval_every,
                               eval_episodes=self.eval_episodes)

    def ddpg_config(self, exploration) -> ddpg.DDPGConfig:
        return ddpg.make_config("baselines", exploration=exploration, total_steps=self.ddpg_steps,
                                eval_every=self.ddpg_eval_every, rollout_steps=self.ddpg_rollout_steps,
                                train_steps=self.ddpg_train_steps, batch_size=self.ddpg_batch_size,
                                num_envs=self.ddpg_num_envs,
                                replay_capacity=max(min(self.ddpg_replay, self.ddpg_steps), self.ddpg_batch_size),
                                eval_episodes=self.eval_episodes)

    def lep_train_config(self) -> LEPTrainConfig:
        return LEPTrainConfig(lr=self.lep_lr, batch_size=self.lep_batch, steps=self.lep_steps,
                              eval_every=self.lep_eval_every, val_windows=self.lep_val_windows)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PipelineConfig":
        return cls(**d)


_COMMON = ("instances", "seeds_per_instance", "seed", "instance_seed", "eval_episodes", "chunk_evals")
_SELECT = ("seed", "rollout_episodes", "solved_only", "min_policies", "fallback_unsolved")
_LEP = ("seed", "lep_h", "lep_hidden", "lep_steps", "lep_eval_every", "lep_batch", "lep_lr", "lep_val_frac",
        "lep_val_windows")
_DDPG = _COMMON + ("ddpg_steps", "ddpg_eval_every", "ddpg_rollout_steps", "ddpg_train_steps", "ddpg_num_envs",
                   "ddpg_batch_size", "ddpg_replay", "lep_scale")
STAGE_FIELDS = {
    "ppo_reach": _COMMON + ("ppo_steps", "ppo_n_steps", "ppo_minibatches", "ppo_epochs", "ppo_num_envs",
                            "ppo_eval_every"),
    "traj_reach": _SELECT,
    "lep1": _LEP,
    "ddpg_lep1_force": _DDPG,
    "ddpg_lep1_circle": _DDPG,
    "traj_force_circle": _SELECT,
    "lep2": _LEP,
}
"""The PipelineConfig fields each stage uses: its done.json config, compared on resume."""


LATER_FIELDS = {"ddpg_num_envs": 1, "ppo_num_envs": 1}
"""PipelineConfig fields added after stages were first stored, with the value those stages had."""


def stage_config(config: PipelineConfig, stage: str) -> dict:
    return {k: getattr(config, k) for k in STAGE_FIELDS[stage]}


PRESETS = {
    # CPU test (minutes, mostly compilation): 2 lanes, a couple of updates, a tiny LEP. Nothing is
    # expected to solve anything; the fallback keeps the data flowing (recorded as such).
    "tiny": dict(instances=2, ppo_steps=256, ppo_n_steps=128, ppo_minibatches=4, ppo_epochs=2, ppo_eval_every=256,
                 ddpg_steps=200, ddpg_eval_every=200, ddpg_train_steps=10, ddpg_batch_size=32, eval_episodes=1,
                 rollout_episodes=2, min_policies=2, fallback_unsolved=True, lep_h=10, lep_hidden=16, lep_steps=40,
                 lep_eval_every=20, lep_batch=16, lep_val_frac=0.25, lep_val_windows=64),
    # CPU, ~10-20 min: 4 instances, a few PPO updates and DDPG cycles, a small LEP; real data flow,
    # still far from solving (fallback on, recorded).
    "quick": dict(instances=4, ppo_steps=40960, ppo_n_steps=2048, ppo_eval_every=8192, ddpg_steps=10000,
                  ddpg_eval_every=2000, eval_episodes=2, rollout_episodes=4, min_policies=4, fallback_unsolved=True,
                  lep_h=25, lep_hidden=64, lep_steps=2000, lep_eval_every=250, lep_val_frac=0.25,
                  lep_val_windows=512),
    # The paper's scale (100 instances per task; the rest ours, see the PAPER_* constants). One
    # program per task on one GPU; solved policies only (>= PAPER_MIN_POLICIES of 100, else an error).
    "paper": dict(),
}
PRESET_NAMES = tuple(PRESETS)


def preset(name: str, **overrides) -> PipelineConfig:
    """The ``name`` preset ("tiny", "quick", "paper") with ``overrides`` (PipelineConfig fields)."""
    if name not in PRESETS:
        raise ValueError(f"unknown pipeline preset {name!r}; valid: {list(PRESET_NAMES)}")
    valid = {f.name for f in dataclasses.fields(PipelineConfig)} - {"preset"}
    unknown = sorted(set(overrides) - valid)
    if unknown:
        raise ValueError(f"pipeline: unknown config field(s) {unknown}; valid: {sorted(valid)}")
    return PipelineConfig(preset=name, **{**PRESETS[name], **overrides})


# --------------------------------------------------------------------------- small helpers

def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.ndarray, jax.Array)):
        return _jsonable(np.asarray(x).tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


def _write_json(path, obj) -> None:
    atomic_write_text(path, json.dumps(_jsonable(obj), indent=1, sort_keys=True) + "\n")


def _write_npz(path, **arrays) -> None:
    import io
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buf.getvalue())


def _read_done(path: Path):
    if not path.exists():
        return None
    try:
        done = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # unreadable: treated as missing (the stage reruns)
    return done if done.get("format") == FORMAT and "run_id" in done else None


def _block(tree):
    jax.tree.map(lambda x: x.block_until_ready() if hasattr(x, "block_until_ready") else x, tree)
    return tree


def _progress(iterable, total, desc, verbose):
    if not verbose:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return iterable
    return tqdm(iterable, total=total, desc=desc, leave=True, mininterval=2.0)


# Threads compiling programs ahead of their use (ours): XLA compiles one program on about one core,
# so two keep both cores of a laptop-class CPU busy while a third thread traces (BENCHMARKS.md,
# "Wall time of the quick preset").
COMPILE_WORKERS = 2

_PROGRAMS = {}
"""In-process cache of compiled programs: key -> compiled callable, or a Future while a background
compilation (``_precompile``) is under way (see the module docstring)."""


def _program(key, lower, opts):
    """The compiled program ``key``: from the cache, from a pending background compilation, or
    ``lower().compile(opts)`` now. A failed background compilation is retried here (its error then
    surfaces in this thread)."""
    value = _PROGRAMS.get(key)
    if isinstance(value, concurrent.futures.Future):
        try:
            value = value.result()
        except BaseException:  # noqa: BLE001
            value = None
        if value is None:
            _PROGRAMS.pop(key, None)
    if value is None:
        value = lower().compile(compiler_options=opts)
    _PROGRAMS[key] = value
    return value


def _precompile(specs, opts):
    """Trace (one background thread) and compile (another) the programs ``specs`` = [(key, lower)] in
    order, registering a Future for each key first, so the stages find them ready or pending and
    compilation overlaps with tracing and with the earlier stages' runs."""
    todo = []
    for key, lower in specs:
        if key not in _PROGRAMS:
            fut = concurrent.futures.Future()
            _PROGRAMS[key] = fut
            todo.append((fut, lower))
    if not todo:
        return
    pool = concurrent.futures.ThreadPoolExecutor(COMPILE_WORKERS, thread_name_prefix="lepjax-compile")

    def compile_one(fut, lowered):
        try:
            fut.set_result(lowered.compile(compiler_options=opts))
        except BaseException as e:  # noqa: BLE001
            fut.set_exception(e)

    def trace_all():
        for fut, lower in todo:
            try:
                lowered = lower()
            except BaseException as e:  # noqa: BLE001
                fut.set_exception(e)
                continue
            pool.submit(compile_one, fut, lowered)
        pool.shutdown(wait=False)

    threading.Thread(target=trace_all, name="lepjax-trace", daemon=True).start()


def _opts_key(opts):
    return tuple(sorted((opts or {}).items()))


def _donate():
    return () if jax.default_backend() == "cpu" else (0,)  # XLA:CPU ignores donation (and warns)


def _lane_layout(config: PipelineConfig):
    """(instance index, seed index) of every lane: lane l -> instance l // S, seed l % S."""
    lanes = np.arange(config.lanes)
    return lanes // config.seeds_per_instance, lanes % config.seeds_per_instance


def _instances(config: PipelineConfig, task: str):
    env = envs.make(task)
    keys = jax.random.split(jax.random.fold_in(jax.random.key(config.instance_seed), TASK_SALT[task]), config.instances)
    params = jax.vmap(env.sample_params)(keys)
    env.validate_params(params)
    return params


def _stage_key(config: PipelineConfig, stage: str):
    return jax.random.fold_in(jax.random.key(config.seed), 100 + STAGES.index(stage))


def _tree_index(tree, idx):
    return jax.tree.map(lambda x: x[np.asarray(idx)], tree)


def _tree_np(tree) -> dict:
    return {f.name: np.asarray(getattr(tree, f.name)) for f in dataclasses.fields(tree)}


# --------------------------------------------------------------------------- agents

def _lep_config_for(config: PipelineConfig) -> LEPConfig:
    """The LEP config the lep stages build (KUKA sizes: 17 observations, 7 actions)."""
    env = envs.make("reach")
    return LEPConfig(int(env.observation_size), int(env.action_size), h=config.lep_h, hidden=config.lep_hidden)


def _agent_setup(config: PipelineConfig, stage: str, lep_config=None, lep_params=None):
    """(agent module, agent config, env, hparams of one lane). DDPG without ``lep_config``: acting only
    (the actor and its normaliser do not depend on the exploration process)."""
    agent, task = TRAIN_STAGES[stage]
    env = envs.make(task)
    if agent == "ppo":
        cfg = config.ppo_config()
        return ppo, cfg, env, ppo.make_hparams(cfg)
    if lep_config is None:
        return ddpg, config.ddpg_config("gaussian"), env, None
    check_compatible(lep_config, env)
    cfg = config.ddpg_config(make_lep_noise(lep_config))
    if lep_params is None:  # shapes only (precompilation): the LEP params are an argument of the program
        lep_params = init_model(jax.random.key(0), lep_config)
    hp = ddpg.make_hparams(cfg, noise={"model": lep_params, "scale": config.lep_scale})
    return ddpg, cfg, env, hp


def _params_like(agent, cfg, env, lanes):
    """Shapes of stacked final acting params (the template ``common.load_state`` needs)."""
    obs, act = int(env.observation_size), int(env.action_size)
    k = jax.random.key(0)
    if agent is ppo:
        one = jax.eval_shape(lambda: ppo.PPOParams(ppo.policy_init(k, cfg, obs, act), ppo.value_init(k, cfg, obs),
                                                   normalize.init((obs,), normalize.PPO_RMS_EPSILON)))
    else:
        one = jax.eval_shape(lambda: ddpg.DDPGParams(ddpg.actor_init(k, cfg, obs, act), ddpg.critic_init(k, cfg, obs, act),
                                                     normalize.init((obs,), normalize.DDPG_RMS_EPSILON)))
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct((lanes,) + x.shape, x.dtype), one)


def _program_key(config, stage, what, extra=()):
    agent, task = TRAIN_STAGES[stage]
    return (what, agent, task, tuple(sorted(stage_config(config, stage).items())), config.lanes) + tuple(extra)


class _TrainSetup(NamedTuple):
    agent: object
    acfg: object
    env: object
    hp: object
    trainer: object
    task: str
    inst: object
    lane_inst: object
    inst_of_lane: np.ndarray
    seed_of_lane: np.ndarray
    keys: object
    n_cycles: int
    n_chunks: int
    specs: list  # [(key, lower)]: one program ("init+chunk") for a one-chunk run, else "init" and "chunk"


def _train_setup(config: PipelineConfig, stage: str, opts, lep_config=None, lep_params=None) -> _TrainSetup:
    agent, acfg, env, hp = _agent_setup(config, stage, lep_config, lep_params)
    _, task = TRAIN_STAGES[stage]
    inst = _instances(config, task)
    inst_of_lane, seed_of_lane = _lane_layout(config)
    lane_inst = _tree_index(inst, inst_of_lane)
    keys = jax.random.split(_stage_key(config, stage), config.lanes)
    trainer = agent.make_train(acfg, env)
    n_cycles = config.chunk_evals * acfg.cycles_per_eval
    n_chunks = acfg.n_evals // config.chunk_evals
    extra = ((lep_config,) if lep_config is not None else ()) + (_opts_key(opts),)
    init = jax.vmap(trainer.init, in_axes=(0, 0, None))
    chunk = jax.vmap(functools.partial(trainer.train_chunk, n_cycles=n_cycles))
    if n_chunks == 1:  # one program: init + the whole run (one MJX program fewer to trace and compile)
        specs = [(_program_key(config, stage, "init+chunk", extra),
                  lambda: jax.jit(lambda k, i, h: chunk(init(k, i, h))).lower(keys, lane_inst, hp))]
    else:
        specs = [(_program_key(config, stage, "init", extra), lambda: jax.jit(init).lower(keys, lane_inst, hp)),
                 (_program_key(config, stage, "chunk", extra), lambda: jax.jit(chunk, donate_argnums=_donate()).lower(
                     jax.eval_shape(init, keys, lane_inst, hp)))]
    return _TrainSetup(agent, acfg, env, hp, trainer, task, inst, lane_inst, inst_of_lane, seed_of_lane, keys,
                       n_cycles, n_chunks, specs)


def _train_stage(ctx, config: PipelineConfig, stage: str, lep_model=None, lep_record=None) -> dict:
    opts = ctx.compiler_options
    su = _train_setup(config, stage, opts, *((lep_model.config, lep_model.params) if lep_model is not None else ()))
    agent, acfg, env, trainer, task = su.agent, su.acfg, su.env, su.trainer, su.task
    t0 = time.perf_counter()
    progs = [_program(key, lower, opts) for key, lower in su.specs]
    ctx.timings["compile_s"] = time.perf_counter() - t0  # tracing + XLA compilation not hidden behind earlier work

    t1 = time.perf_counter()
    period_metrics = []
    state = None
    if su.n_chunks > 1:
        state = _block(progs[0](su.keys, su.lane_inst, su.hp))
    for _ in _progress(range(su.n_chunks), su.n_chunks, f"{stage} ({config.lanes} lanes)", ctx.verbose):
        state, metrics = progs[0](su.keys, su.lane_inst, su.hp) if su.n_chunks == 1 else progs[1](state)
        metrics = jax.device_get(metrics)  # blocks
        # per-cycle scalars -> means per curve point: (L, chunk_evals)
        with warnings.catch_warnings():  # episode_return is NaN in cycles where no episode ended
            warnings.simplefilter("ignore", RuntimeWarning)
            per = {k: np.nanmean(np.asarray(v, np.float64).reshape(config.lanes, config.chunk_evals, -1), axis=-1)
                   for k, v in metrics.items() if k not in ("eval_return", "eval_step") and np.ndim(v) == 2}
        period_metrics.append(per)
    ctx.timings["train_s"] = time.perf_counter() - t1
    env_steps = int(np.asarray(state.env_steps)[0])

    curve = np.asarray(state.curve, np.float64)  # (L, n_evals)
    length = env.episode_length
    curve_n = curve / length
    thr = envs.threshold(task)
    final = curve_n[:, -1]
    solved = final >= thr
    metrics_out = {f"metric_{k}": np.concatenate([p[k] for p in period_metrics], axis=1) for k in period_metrics[0]}
    d = ctx.dir
    _write_npz(d / "instances.npz", **_tree_np(su.inst))
    common.save_state(d / "params.npz", agent.params_of(state))
    _write_npz(d / "curves.npz", curve=curve, curve_normalised=curve_n, eval_steps=trainer.eval_steps,
               final_normalised=final, solved=solved, threshold=thr, episode_length=length,
               lane_instance=su.inst_of_lane, lane_seed=su.seed_of_lane, **metrics_out)
    sps = config.lanes * env_steps / max(ctx.timings["train_s"], 1e-9)
    counts = {"agent": agent.WHO, "task": task, "lanes": config.lanes, "instances": config.instances,
              "seeds_per_instance": config.seeds_per_instance, "env_steps_per_lane": env_steps,
              "env_steps_per_s": sps, "n_evals": acfg.n_evals, "threshold": thr,
              "solved": int(solved.sum()), "solved_fraction": float(solved.mean()),
              "final_normalised_mean": float(final.mean()), "final_normalised_max": float(final.max()),
              "final_normalised_median": float(np.median(final))}
    if lep_record is not None:
        counts["exploration"] = {"process": "lep", "scale": config.lep_scale, **lep_record}
    return counts


# --------------------------------------------------------------------------- trajectories

def _rollout_spec(config: PipelineConfig, stage: str, opts):
    """(key, lower) of the rollout program of the policies of training stage ``stage``:
    (stacked params, lane instances, lane keys) -> ``rollout_episodes`` noise-free episodes per lane."""
    agent, acfg, env, _ = _agent_setup(config, stage)
    act = agent.make_train(acfg, env).act
    episodes = config.rollout_episodes

    def lane(params, inst, key):
        def pol(ps, obs, env_state, p, t):
            return jnp.clip(act(params, obs), -1.0, 1.0), ps

        def one(k):
            r = envs.rollout(env, pol, k, inst)
            return {"obs": r["obs"], "action": r["action"], "alive": r["alive"], "reward": r["reward"]}

        return jax.vmap(one)(jax.random.split(key, episodes))

    _, task = TRAIN_STAGES[stage]
    like = (_params_like(agent, acfg, env, config.lanes),
            _tree_index(_instances(config, task), _lane_layout(config)[0]),
            jax.eval_shape(lambda: jax.random.split(jax.random.key(0), config.lanes)))
    return (_program_key(config, stage, "rollout", (episodes, _opts_key(opts))),
            lambda: jax.jit(jax.vmap(lane)).lower(*like))


def _select(final_norm: np.ndarray, threshold: float, config: PipelineConfig, who: str):
    """Indices of the lanes (policies) whose trajectories count, and the selection record."""
    n = len(final_norm)
    solved = np.flatnonzero(final_norm >= threshold)
    order = np.argsort(-final_norm, kind="stable")
    fallback = False
    if not config.solved_only:
        use = np.arange(n)
    elif len(solved) >= config.min_policies:
        use = solved
    elif config.fallback_unsolved:
        fallback = True
        use = np.sort(order[:max(config.min_policies, len(solved))])
    else:
        raise NotEnoughSolved(
            f"{who}: only {len(solved)} of {n} policies reached the threshold {threshold} (normalised final "
            f"return), fewer than min_policies={config.min_policies}. Train longer, lower min_policies, or set "
            "fallback_unsolved=True to use the best policies anyway (recorded as such)."
        )
    record = {"rule": "final noise-free eval normalised return >= threshold" if config.solved_only else "all policies",
              "threshold": float(threshold), "n_policies": int(n), "n_solved": int(len(solved)),
              "solved_fraction": float(len(solved) / n), "n_used": int(len(use)), "n_used_solved":
              int(np.isin(use, solved).sum()), "fallback_used": fallback, "min_policies": config.min_policies,
              "used_lanes": use.tolist(), "final_normalised": final_norm.tolist()}
    return use, record


class Policies(NamedTuple):
    """The final policies of a training stage (``load_policies``). params: stacked acting params
    (leading lane axis); act(params_of_one_lane, obs) -> action; instances: TaskParams (N, ...);
    lane_instances: TaskParams (L, ...); curves: the arrays of curves.npz."""

    stage: str
    task: str
    params: object
    act: object
    instances: object
    lane_instances: object
    curves: dict


def load_policies(out_dir, stage: str, config: PipelineConfig) -> Policies:
    """Load the stacked final policies a training stage (``ppo_reach``, ``ddpg_lep1_force``,
    ``ddpg_lep1_circle``) saved under ``out_dir/<stage>/``, for ``config`` (its sizes)."""
    if stage not in TRAIN_STAGES:
        raise ValueError(f"load_policies: {stage!r} is not a training stage; those are {list(TRAIN_STAGES)}")
    d = Path(out_dir) / stage
    _, task = TRAIN_STAGES[stage]
    agent_mod, acfg, env, _ = _agent_setup(config, stage)
    params = common.load_state(d / "params.npz", _params_like(agent_mod, acfg, env, config.lanes))
    with np.load(d / "curves.npz") as f:
        curves = {k: f[k] for k in f.files}
    with np.load(d / "instances.npz") as f:
        inst = envs.TaskParams(**{k: jnp.asarray(f[k]) for k in f.files})
    act = agent_mod.make_train(acfg, env).act
    return Policies(stage, task, params, act, inst, _tree_index(inst, curves["lane_instance"]), curves)


def _collect(ctx, config: PipelineConfig, stage: str, train_done: dict) -> tuple:
    """Roll out every policy of ``stage`` noise-free; (dataset of the counted ones, counts)."""
    agent, task = TRAIN_STAGES[stage]
    env = envs.make(task)
    lanes = config.lanes
    pol = load_policies(ctx.out, stage, config)
    params, lane_inst = pol.params, pol.lane_instances
    final = np.asarray(pol.curves["final_normalised"], np.float64)
    inst_of_lane, seed_of_lane = pol.curves["lane_instance"], pol.curves["lane_seed"]
    inst_np = _tree_np(pol.instances)
    use, selection = _select(final, envs.threshold(task), config, stage)
    keys = jax.random.split(jax.random.fold_in(_stage_key(config, ctx.stage), TASK_SALT[task]), lanes)
    t0 = time.perf_counter()
    prog = _program(*_rollout_spec(config, stage, ctx.compiler_options), ctx.compiler_options)
    t1 = time.perf_counter()
    out = jax.device_get(prog(params, lane_inst, keys))  # (L, E, T(+1), ...)
    ctx.timings["compile_s"] = ctx.timings.get("compile_s", 0.0) + t1 - t0
    ctx.timings[f"rollout_{task}_s"] = time.perf_counter() - t1
    ret_n = np.asarray(out["reward"]).sum(-1) / env.episode_length  # (L, E)
    selection["rollout_normalised_mean"] = ret_n.mean(1).tolist()
    selection["rollout_solved_episodes"] = int((ret_n[use] >= envs.threshold(task)).sum())
    flat = {k: np.asarray(v)[use].reshape((-1,) + np.asarray(v).shape[2:]) for k, v in out.items() if k != "reward"}
    prov = {"source": SOURCE[stage], "env": task, "task": task, "agent": agent, "pipeline_stage": ctx.stage,
            "policy_stage": stage, "policy_stage_run_id": train_done["run_id"], "noise_free": True,
            "episodes_per_policy": config.rollout_episodes, "seed": config.seed, "instance_seed": config.instance_seed,
            "lanes": use.tolist(), "instances": inst_of_lane[use].tolist(), "seeds": seed_of_lane[use].tolist(),
            "instance_params": {k: v[inst_of_lane[use]].tolist() for k, v in inst_np.items()},
            "selection": selection}
    if "exploration" in train_done.get("counts", {}):
        prov["exploration"] = train_done["counts"]["exploration"]
    data = TrajectoryDataset.from_rollouts(flat, prov)
    counts = {f"{task}_policies": lanes, f"{task}_solved": selection["n_solved"],
              f"{task}_solved_fraction": selection["solved_fraction"], f"{task}_used": selection["n_used"],
              f"{task}_fallback_used": selection["fallback_used"], f"{task}_trajectories": data.count,
              f"{task}_rollout_normalised_mean": float(ret_n[use].mean())}
    return data, counts


def _traj_stage(ctx, config, stages: tuple) -> dict:
    datasets, counts = [], {}
    for st in stages:
        data, c = _collect(ctx, config, st, ctx.inputs[st])
        datasets.append(data)
        counts.update(c)
    data = datasets[0] if len(datasets) == 1 else concat(datasets)
    data.save(ctx.dir / "dataset.npz")
    counts.update({"trajectories": data.count, "horizon": data.horizon, "valid_steps": int(data.lengths.sum()),
                   "sources": [r["source"] for r in data.provenance["sources"]],
                   "fallback_used": any(counts[k] for k in counts if k.endswith("_fallback_used"))})
    return counts


# --------------------------------------------------------------------------- LEP

def _lep_stage(ctx, config: PipelineConfig, data_stage: str, ready_for: str = None) -> dict:
    data_path = ctx.out / data_stage / "dataset.npz"
    data = TrajectoryDataset.load(data_path)
    k_split, k_train = jax.random.split(_stage_key(config, ctx.stage))
    train, held = data.split(k_split, config.lep_val_frac)
    lcfg = LEPConfig(data.obs_size, data.act_size, h=config.lep_h, hidden=config.lep_hidden)
    tcfg = config.lep_train_config()
    t0 = time.perf_counter()
    params, hist = train_lep(k_train, lcfg, train, held, tcfg, verbose=ctx.verbose)
    ctx.timings["train_s"] = time.perf_counter() - t0
    marginal = _marginal_gaussian_nll(train, held)
    summary = {**data.provenance, "training": {**summarize(hist), "train_config": tcfg.to_dict(),
                                               "val_nll_marginal_gaussian": marginal,
                                               "n_train": train.count, "n_held_out": held.count,
                                               "held_out_indices": held.provenance["subset"]["indices"]},
               "pipeline": {"stage": ctx.stage, "dataset": f"{data_stage}/dataset.npz",
                            "dataset_run_id": ctx.inputs[data_stage]["run_id"], "ready_for": ready_for}}
    path = ctx.dir / "lep.npz"
    save_lep(path, params, lcfg, summary)
    _write_npz(ctx.dir / "history.npz", **{k: v for k, v in hist.items() if k != "norm"})
    model = load_lep(path)  # round trip
    if ready_for is not None:
        check_compatible(model, envs.make(ready_for))
    return {"trajectories": data.count, "n_train": train.count, "n_held_out": held.count,
            "train_windows": train.num_windows(config.lep_h), "lep_config": lcfg.to_dict(),
            "sources": [r["source"] for r in data.provenance["sources"]],
            "val_nll_init": float(hist["val_nll_init"]), "final_val_nll": float(hist["val_nll"][-1]),
            "best_val_nll": float(np.nanmin(hist["val_nll"])), "final_train_nll": float(hist["train_nll"][-1]),
            "val_nll_marginal_gaussian": marginal, "ready_for": ready_for}


def _marginal_gaussian_nll(train: TrajectoryDataset, held: TrajectoryDataset) -> float:
    """Held-out NLL (nats per action dim) of one state-independent diagonal Gaussian fitted to the
    training actions: the reference an LEP must beat to have learned anything state-dependent."""
    a_tr, a_ho = train.actions[train.mask].astype(np.float64), held.actions[held.mask].astype(np.float64)
    mu, sd = a_tr.mean(0), np.maximum(a_tr.std(0), np.exp(LOG_STD_MIN))
    nll = 0.5 * np.log(2 * np.pi * sd ** 2) + 0.5 * ((a_ho - mu) / sd) ** 2
    return float(nll.mean())


def _lep_record(ctx, lep_stage: str):
    path = ctx.out / lep_stage / "lep.npz"
    model = load_lep(path)
    return model, {"lep_stage": lep_stage, "lep_path": f"{lep_stage}/lep.npz", "lep_run_id": ctx.inputs[lep_stage]["run_id"],
                   "lep_config": model.config.to_dict(),
                   "lep_sources": [s.get("source") for s in model.metadata.get("data", {}).get("sources", [])]}


# --------------------------------------------------------------------------- stages

def _run_ppo_reach(ctx, config):
    return _train_stage(ctx, config, "ppo_reach")


def _run_traj_reach(ctx, config):
    return _traj_stage(ctx, config, ("ppo_reach",))


def _run_lep1(ctx, config):
    return _lep_stage(ctx, config, "traj_reach")


def _run_ddpg(stage):
    def run(ctx, config):
        model, record = _lep_record(ctx, "lep1")
        return _train_stage(ctx, config, stage, model, record)
    return run


def _run_traj_force_circle(ctx, config):
    return _traj_stage(ctx, config, ("ddpg_lep1_force", "ddpg_lep1_circle"))


def _run_lep2(ctx, config):
    return _lep_stage(ctx, config, "traj_force_circle", ready_for="circle_force")


RUNNERS = {"ppo_reach": _run_ppo_reach, "traj_reach": _run_traj_reach, "lep1": _run_lep1,
           "ddpg_lep1_force": _run_ddpg("ddpg_lep1_force"), "ddpg_lep1_circle": _run_ddpg("ddpg_lep1_circle"),
           "traj_force_circle": _run_traj_force_circle, "lep2": _run_lep2}


@dataclasses.dataclass
class _Ctx:
    stage: str
    out: Path
    dir: Path
    inputs: dict  # input stage -> its done record
    verbose: bool
    compiler_options: dict = None
    timings: dict = dataclasses.field(default_factory=dict)


class PipelineResult(NamedTuple):
    """records: stage -> its done.json dict; status: stage -> "ran" / "skipped"; reasons: why it ran."""

    out_dir: Path
    config: PipelineConfig
    records: dict
    status: dict
    reasons: dict
    seconds: float

    def path(self, stage: str, name: str) -> Path:
        return self.out_dir / stage / name


def _stage_specs(config: PipelineConfig, stage: str, opts) -> list:
    """[(key, lower)] of the MJX programs ``stage`` will need (none for the LEP stages)."""
    if stage in TRAIN_STAGES:
        lep_config = _lep_config_for(config) if TRAIN_STAGES[stage][0] == "ddpg" else None
        return _train_setup(config, stage, opts, lep_config).specs
    if stage.startswith("traj"):
        return [_rollout_spec(config, st, opts) for st in INPUTS[stage]]
    return []


def plan(config: PipelineConfig, out_dir, *, force=False, redo=()) -> dict:
    """What ``run_pipeline`` would do now, without doing it: stage -> None (skip) or the reason it
    would run. Raises StageConfigError like ``run_pipeline``."""
    out = Path(out_dir)
    reasons, reran = {}, set()
    for name in STAGES:
        done = _read_done(out / name / "done.json")
        if done is not None:
            done["_path"] = str(out / name / "done.json")
        reasons[name] = _reason(name, done, config, force, redo, reran, None)
        if reasons[name] is not None:
            reran.add(name)
    return reasons


def _reason(name, done, config, force, redo, reran, current_inputs):
    if done is None:
        return "no done.json"
    if name in redo:
        return "redo requested"
    ups = [i for i in INPUTS[name] if i in reran]
    if ups:
        return f"input stage {', '.join(ups)} reran"
    if current_inputs is not None and done.get("inputs") != current_inputs:
        return "built from other input outputs than the current ones"
    new = _jsonable(stage_config(config, name))
    # a stage stored before a field existed ran with that field's default
    old = {**{k: v for k, v in LATER_FIELDS.items() if k in new}, **(done.get("config") or {})}
    if old != new:
        if not force:
            diff = {k: (old.get(k), new.get(k)) for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)}
            raise StageConfigError(
                f"stage {name!r} in {done.get('_path', '?')} was made with another config: {diff} (done, now). "
                "Pass force=True (--force) to redo it and every later stage, or use another output folder."
            )
        return "config changed (force)"
    return None


def run_pipeline(config: PipelineConfig, out_dir, *, force: bool = False, redo=(), verbose: bool = True,
                 until: str = None, compiler_options: dict = None, precompile: bool = True) -> PipelineResult:
    """Run the stages in order, skipping those whose outputs exist (module docstring: the resume rule).
    ``redo``: stage names to rerun regardless (their later stages follow). ``until``: stop after this
    stage. ``compiler_options``: XLA options for the MJX programs (e.g. ``CPU_FAST_COMPILE`` halves
    CPU compile time for tiny runs; results agree to float rounding); recorded, not part of the
    stage configs. ``precompile``: trace and compile the MJX programs of every stage that will run in
    background threads from the start (``_precompile``), so compilation overlaps with tracing and
    with the earlier stages; a stage's ``compile_s`` is then the time it still had to wait.
    Returns a PipelineResult; also writes ``out_dir/pipeline.json`` (the table's data)."""
    if not isinstance(config, PipelineConfig):
        raise ValueError(f"run_pipeline: config must be a PipelineConfig (pipeline.preset), got {type(config).__name__}")
    redo = tuple(redo)
    bad = sorted(set(redo) - set(STAGES)) + ([until] if until is not None and until not in STAGES else [])
    if bad:
        raise ValueError(f"run_pipeline: unknown stage(s) {bad}; stages: {list(STAGES)}")
    out = Path(out_dir)
    t_start = time.perf_counter()
    todo = [st for st, r in plan(config, out, force=force, redo=redo).items() if r is not None]  # raises early
    if until is not None:
        todo = [st for st in todo if STAGES.index(st) <= STAGES.index(until)]
    if precompile and todo:
        _precompile([spec for st in todo for spec in _stage_specs(config, st, compiler_options)], compiler_options)
    out.mkdir(parents=True, exist_ok=True)
    records, status, reasons, reran = {}, {}, {}, set()
    for name in STAGES:
        d = out / name
        done_path = d / "done.json"
        done = _read_done(done_path)
        if done is not None:
            done["_path"] = str(done_path)
        inputs = {i: records[i]["run_id"] for i in INPUTS[name]}
        reason = _reason(name, done, config, force, redo, reran, inputs)
        if reason is None:
            done.pop("_path", None)
            records[name], status[name] = done, "skipped"
            if verbose:
                print(f"[{name}] skipped: outputs exist (run {done['run_id'][:8]}, {done['timings']['total_s']:.1f} s)",
                      flush=True)
        else:
            if verbose:
                print(f"[{name}] running: {reason}", flush=True)
            if done_path.exists():
                done_path.unlink()  # first: a half-redone stage must never look done
            if d.exists():
                shutil.rmtree(d)
            d.mkdir(parents=True)
            ctx = _Ctx(name, out, d, {i: records[i] for i in INPUTS[name]}, verbose, compiler_options)
            t0 = time.perf_counter()
            counts = RUNNERS[name](ctx, config)
            ctx.timings["total_s"] = time.perf_counter() - t0
            record = {"format": FORMAT, "stage": name, "run_id": uuid.uuid4().hex, "inputs": inputs,
                      "config": _jsonable(stage_config(config, name)), "pipeline_config": config.to_dict(),
                      "timings": ctx.timings, "memory": sharding.peak_memory(), "counts": counts,
                      "compiler_options": compiler_options or {},
                      "outputs": sorted(p.name for p in d.iterdir()), "metadata": run_metadata(config.to_dict())}
            _write_json(done_path, record)  # LAST
            records[name], status[name], reasons[name] = json.loads(done_path.read_text()), "ran", reason
            reran.add(name)
            if verbose:
                print(f"[{name}] done in {ctx.timings['total_s']:.1f} s", flush=True)
        if name == until:
            break
    result = PipelineResult(out, config, records, status, reasons, time.perf_counter() - t_start)
    _write_json(out / "pipeline.json", {"config": config.to_dict(), "status": status, "reasons": reasons,
                                        "seconds": result.seconds, "rows": table_rows(result),
                                        "metadata": run_metadata(config.to_dict())})
    return result


# --------------------------------------------------------------------------- reporting

def table_rows(result: PipelineResult) -> list:
    rows = []
    for name in STAGES:
        if name not in result.records:
            continue
        r = result.records[name]
        c, t = r["counts"], r["timings"]
        row = {"stage": name, "status": result.status[name], "seconds": t.get("total_s"),
               "compile_s": t.get("compile_s"), "what": ""}
        if name in TRAIN_STAGES:
            row["what"] = (f"{c['lanes']} lanes x {c['env_steps_per_lane']} steps, {c['env_steps_per_s']:.0f} steps/s; "
                           f"solved {c['solved']}/{c['lanes']} (final norm. mean {c['final_normalised_mean']:.3f}, "
                           f"thr {c['threshold']})")
        elif name.startswith("traj"):
            parts = []
            for task in ("reach", "force", "circle"):
                if f"{task}_used" in c:
                    fb = " fallback" if c[f"{task}_fallback_used"] else ""
                    parts.append(f"{task}: {c[f'{task}_solved']}/{c[f'{task}_policies']} solved, "
                                 f"{c[f'{task}_used']} used{fb}")
            row["what"] = f"{c['trajectories']} trajectories; " + "; ".join(parts)
        else:
            marg = c.get("val_nll_marginal_gaussian")
            row["what"] = (f"{c['n_train']}+{c['n_held_out']} traj, val NLL {c['val_nll_init']:.3f} -> "
                           f"{c['final_val_nll']:.3f}" + (f" (marginal Gaussian {marg:.3f})" if marg is not None else "")
                           + f"; sources {', '.join(c['sources'])}"
                           + (f"; ready for {c['ready_for']}" if c.get("ready_for") else ""))
        rows.append(row)
    return rows


def stage_table(result: PipelineResult) -> str:
    """A plain-text table: stage, ran/skipped, seconds (of the run that made the outputs), compile
    seconds, and what it holds (lanes, solved fractions, trajectory counts, LEP validation NLL)."""
    rows = table_rows(result)
    head = f"{'stage':<18} {'status':<8} {'time s':>8} {'compile':>8}  what"
    lines = [head, "-" * len(head)]
    for r in rows:
        comp = f"{r['compile_s']:.1f}" if r["compile_s"] is not None else "-"
        lines.append(f"{r['stage']:<18} {r['status']:<8} {r['seconds']:>8.1f} {comp:>8}  {r['what']}")
    lines.append(f"pipeline wall time this invocation: {result.seconds:.1f} s ({result.out_dir})")
    return "\n".join(lines)


__all__ = ["PipelineConfig", "PipelineResult", "Policies", "load_policies", "CPU_FAST_COMPILE", "StageConfigError", "NotEnoughSolved", "PRESETS", "PRESET_NAMES",
           "STAGES", "INPUTS", "STAGE_FIELDS", "preset", "stage_config", "run_pipeline", "plan", "stage_table",
           "table_rows", "FORMAT"]
