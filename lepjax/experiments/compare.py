"""Figures 3-7: DDPG (Gaussian / OU / pink grids), DDPG + LEP (an h grid) and PPO on one KUKA task.

One ``CompareConfig`` is one experiment (a task, its instances and seeds, the method grids). Every
method family is one *group* of lanes, values x instances x seeds (lane ``(v, i, s)`` at
``(v * I + i) * S + s``), trained as one jitted program. With ``run(merge=True)`` the DDPG
action-noise groups (Gaussian, OU, pink) share one program through ``exploration.make_switch``, and
so do the DDPG + LEP groups of the h grid (each lane carries every h's LEP and samples its own); on a
GPU a step of 3L lanes costs about what one of L does. Each lane then runs the same computation as
alone, but XLA picks kernels by shape, so float rounding differs with the lane count (1e-7 after 400
steps, tested) and long runs drift apart chaotically (fig3 quick: Gaussian final return 0.046 merged
vs 0.042 alone): the default, ``merge=False``, keeps the stored numbers reproducible bit for bit.
Lanes are sharded over all visible devices by ``lepjax.sharding.lane_parallel``.
Every lane of instance i and seed s gets the same PRNG key in every group (common random numbers:
paired comparisons across methods).

  cfg = compare.preset("fig3", "quick")
  compare.run(cfg, "runs/quick/fig3")      # resumable: groups done are skipped, a group cut short
                                           # continues from its last checkpoint (chunk boundary)

Run directory (all writes atomic): ``config.json`` (the config, metadata, git commit, seeds, the LEP
files used), ``pipeline/`` (the continuous-learning pipeline that provides LEP1 / LEP2, see
``lepjax.lep.pipeline``, with ``leps/<stage>_h<h>.npz``: LEPs for other window lengths, trained on the
pipeline's data; ``run(pipeline_dir=...)`` puts it elsewhere, e.g. shared by figures),
``groups/<name>.npz`` (curves of a finished group), ``ckpt/<name>.npz`` + ``.json`` (the
state of an unfinished program after its last chunk; ``<a>+<b>`` for a shared one), ``timings.json``
(per program: seconds waited for its compilation and spent in its chunks, summed over resumed calls
(on several devices, where programs compile at their first call, the first chunk includes that),
env-steps/s, and the process' peak device and host memory when it finished; per
``experiments.reproduce`` call: its wall time). Resuming gives
the numbers of an uninterrupted run: the chunks are the same jitted program on the same state (tested).

Compilation: before the first group runs, every unfinished group's init and chunk programs are
traced (one background thread: tracing holds the GIL) and compiled (``COMPILE_WORKERS`` threads),
so later groups compile while earlier ones train; an ahead-of-time compile fills the program's jit
cache, so the run finds it ready. (On more than one device the sharded programs compile at their
first call instead.)
"""
import concurrent.futures
import dataclasses
import io
import json
import threading
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from lepjax import envs, exploration, sharding
from lepjax.agents import common, ddpg, ppo
from lepjax.exploration import stack_params
from lepjax.io import atomic_write_bytes, atomic_write_text, run_metadata
from lepjax.lep import pipeline as lep_pipeline
from lepjax.lep import LEPConfig, load, load_lep, make_lep_noise, save_lep, summarize, train_lep
from lepjax.pytree import tree_bytes

FORMAT = "lepjax.experiments.compare/1"
TIMINGS_FORMAT = "lepjax.experiments.timings/1"
FIG_TASK = {"fig3": ("reach", "lep1"), "fig4": ("force", "lep1"), "fig5": ("circle", "lep1"),
            "fig6": ("circle_force", "lep2"), "fig7": ("circle_force", "lep2")}
LEP_DATA_STAGE = {"lep1": "traj_reach", "lep2": "traj_force_circle"}
SIGMA_GRID = (0.05, 0.1, 0.2, 0.3, 0.5)  # SPEC section 6: Gaussian, OU (and pink) sigma grid
H_GRID = (10, 25, 50, 100)  # SPEC section 6: LEP window lengths (suggested)
PAPER_INSTANCES = {"fig3": 6, "fig4": 6, "fig5": 18, "fig6": 50, "fig7": 50}  # paper Figs. 3-7
PAPER_SEEDS = 3  # SPEC section 6: at least 3 seeds per instance (the paper never says)
PAPER_MAX_LANES = 300
"""Most lanes per program in the ``paper`` preset (ours). A DDPG lane's state is about 162 MiB (its
1e6-transition replay ring, 170 B each), so 300 lanes hold about 48 GiB: they fit one 80 GB H100. On an H100,
300 lanes x 8 envs stepped at 710 k env-steps/s (BENCHMARKS.md). Fig. 6's 750-lane noise groups run
as 3 blocks of 250."""
MEMORY_FRACTION = 0.9
"""A program whose train state needs more than this fraction of a device's memory limit is refused
before it starts (ours: XLA needs the rest for temporaries)."""
COMPILE_WORKERS = lep_pipeline.COMPILE_WORKERS  # threads compiling groups ahead of their run


@dataclasses.dataclass(frozen=True)
class CompareConfig:
    fig: str
    preset: str = "custom"
    instances: int = 6
    seeds: int = PAPER_SEEDS
    total_steps: int = lep_pipeline.PAPER_DDPG_STEPS
    eval_every: int = lep_pipeline.PAPER_EVAL_EVERY  # one grid for every method (multiple of 100 and ppo_n_steps)
    eval_episodes: int = lep_pipeline.PAPER_EVAL_EPISODES
    chunk_evals: int = 1  # curve points per jitted chunk (= checkpoint / progress granularity)
    gaussian: tuple = SIGMA_GRID
    ou: tuple = SIGMA_GRID
    pink: tuple = ()
    lep_h: tuple = H_GRID
    ppo: bool = True
    ppo_n_steps: int = 2048
    ppo_minibatches: int = 32
    ppo_epochs: int = 10
    ppo_num_envs: int = 1  # envs per PPO lane (PPOConfig.num_envs; an update is ppo_n_steps x this)
    ddpg_replay: int = 1_000_000
    ddpg_train_steps: int = 50
    ddpg_num_envs: int = 1  # envs per DDPG lane (DDPGConfig.num_envs; Baselines: 1)
    max_lanes: int = 0  # most lanes per program (0: no limit); a bigger group runs as equal blocks in turn
    seed: int = 0
    instance_seed: int = 1000  # instances differ from the pipeline's (fold_in salt per task as there)
    pipeline_preset: str = "paper"  # the lep.pipeline preset whose LEP1 / LEP2 (and data) are used
    pipeline_overrides: tuple = ()  # ((PipelineConfig field, value), ...) on top of that preset

    def __post_init__(self):
        if self.fig not in FIG_TASK:
            raise ValueError(f"compare: unknown figure {self.fig!r}; valid: {sorted(FIG_TASK)}")
        for name in ("instances", "seeds", "total_steps", "eval_every", "eval_episodes", "chunk_evals",
                     "ppo_n_steps", "ppo_minibatches", "ppo_epochs", "ppo_num_envs", "ddpg_replay",
                     "ddpg_train_steps", "ddpg_num_envs"):
            common.positive_int("compare", name, getattr(self, name))
        if isinstance(self.max_lanes, bool) or not isinstance(self.max_lanes, (int, np.integer)) or self.max_lanes < 0:
            raise ValueError(f"compare: max_lanes must be an int >= 0 (0: no limit), got {self.max_lanes!r}")
        for name in ("gaussian", "ou", "pink"):
            vals = tuple(float(v) for v in getattr(self, name))
            if any(not v > 0 for v in vals):
                raise ValueError(f"compare: {name} sigmas must be > 0, got {vals}")
            object.__setattr__(self, name, vals)
        object.__setattr__(self, "lep_h", tuple(common.positive_int("compare", "lep_h", h) for h in self.lep_h))
        if not (self.gaussian or self.ou or self.pink or self.lep_h or self.ppo):
            raise ValueError("compare: no method to run (every grid is empty and ppo is off)")
        pairs = tuple(self.pipeline_overrides)
        if any(not (isinstance(kv, (tuple, list)) and len(kv) == 2 and isinstance(kv[0], str)) for kv in pairs):
            raise ValueError(f"compare: pipeline_overrides must be (field, value) pairs, got {self.pipeline_overrides!r}")
        object.__setattr__(self, "pipeline_overrides", tuple((str(k), v) for k, v in pairs))
        self.pipeline_config()  # validates the preset name and the overrides
        for g in self.groups():  # the agents check grid divisibility (eval_every vs 100 / ppo_n_steps)
            self.agent_config(g, lep_config=LEPConfig(17, 7, h=self.lep_h[0]) if _is_lep(g) else None)
        if (self.total_steps // self.eval_every) % self.chunk_evals:
            raise ValueError(f"compare: chunk_evals {self.chunk_evals} must divide the "
                             f"{self.total_steps // self.eval_every} curve points")

    @property
    def task(self) -> str:
        return FIG_TASK[self.fig][0]

    def pipeline_config(self) -> lep_pipeline.PipelineConfig:
        """The continuous-learning pipeline that provides this figure's LEP."""
        return lep_pipeline.preset(self.pipeline_preset, **dict(self.pipeline_overrides))

    @property
    def lep_stage(self) -> str:
        return FIG_TASK[self.fig][1]

    def groups(self) -> list:
        """Names of the method groups, in run order."""
        out = [f"ddpg_{n}" for n in ("gaussian", "ou", "pink") if getattr(self, n)]
        out += [f"lep_h{h}" for h in self.lep_h]
        return out + (["ppo"] if self.ppo else [])

    def values(self, group: str) -> tuple:
        """The grid values of a group (sigma for DDPG noises, the LEP scale 1.0, PPO: (0.0,))."""
        if group.startswith("ddpg_"):
            return getattr(self, group[5:])
        return (1.0,) if _is_lep(group) else (0.0,)

    def agent_config(self, group: str, lep_config=None):
        common_kw = dict(total_steps=self.total_steps, eval_every=self.eval_every, eval_episodes=self.eval_episodes)
        if group == "ppo":
            return ppo.make_config("baselines", n_steps=self.ppo_n_steps, num_envs=self.ppo_num_envs,
                                   n_minibatches=self.ppo_minibatches, n_epochs=self.ppo_epochs, **common_kw)
        noise = make_lep_noise(lep_config) if _is_lep(group) else group[5:]
        return ddpg.make_config("baselines", exploration=noise, train_steps=self.ddpg_train_steps,
                                num_envs=self.ddpg_num_envs,
                                replay_capacity=max(min(self.ddpg_replay, self.total_steps), 64), **common_kw)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


LATER_FIELDS = {"ddpg_num_envs": 1, "ppo_num_envs": 1, "max_lanes": 0, "pipeline_overrides": []}
"""CompareConfig fields added after runs were first stored, with the value those runs had."""


def preset(fig: str, name: str, **overrides) -> CompareConfig:
    """``quick`` (CPU, minutes: tiny but real), ``paper`` (the paper's instance counts, 3 seeds, full
    grids), ``tiny`` (tests)."""
    if fig not in FIG_TASK:
        raise ValueError(f"compare: unknown figure {fig!r}; valid: {sorted(FIG_TASK)}")
    presets = {
        "tiny": dict(instances=1, seeds=1, total_steps=400, eval_every=200, eval_episodes=1, gaussian=(0.2,),
                     ou=(), lep_h=(10,), ppo=True, ppo_n_steps=200, ppo_minibatches=4, ppo_epochs=1,
                     ddpg_train_steps=10, pipeline_preset="tiny"),
        # 2 instances x 1 seed; sigma 0.2 only; the LEP of the "tiny" pipeline (its PPO does not learn
        # in 256 steps: the LEP is real but untrained, so quick shows the data flow, not the claim);
        # PPO with short updates (256 steps) to share the 6 400-step grid (LCM of 100 and 256).
        "quick": dict(instances=2, seeds=1, total_steps=25_600, eval_every=6_400, eval_episodes=2,
                      gaussian=(0.2,), ou=(0.2,), lep_h=(lep_pipeline.PRESETS["tiny"]["lep_h"],), ppo=True,
                      ppo_n_steps=256, ppo_minibatches=4, ppo_epochs=4, chunk_evals=2, pipeline_preset="tiny"),
        "paper": dict(instances=PAPER_INSTANCES[fig], seeds=PAPER_SEEDS, pink=SIGMA_GRID, chunk_evals=4,
                      max_lanes=PAPER_MAX_LANES),
    }
    if name not in presets:
        raise ValueError(f"compare: unknown preset {name!r}; valid: {sorted(presets)}")
    return CompareConfig(fig=fig, preset=name, **{**presets[name], **overrides})


# --------------------------------------------------------------------------- LEP models

def lep_model(config: CompareConfig, run_dir: Path, h: int, verbose=True, pipeline_dir=None):
    """The LEP of window length h: the pipeline's LEP1 / LEP2 if h is the pipeline's, else one trained
    with the pipeline's LEP settings on the same data (cached in ``<pipeline_dir>/leps``). The pipeline
    runs (or resumes) in ``pipeline_dir``, default ``run_dir/pipeline``. Returns (model, record)."""
    pcfg = config.pipeline_config()
    pdir = Path(run_dir) / "pipeline" if pipeline_dir is None else Path(pipeline_dir)
    lep_pipeline.run_pipeline(pcfg, pdir, until=config.lep_stage, verbose=verbose)
    env = envs.make(config.task)
    if h == pcfg.lep_h:
        path = pdir / config.lep_stage / "lep.npz"
    else:
        path = pdir / "leps" / f"{config.lep_stage}_h{h}.npz"
        if not path.exists():
            data = load(pdir / LEP_DATA_STAGE[config.lep_stage] / "dataset.npz")
            key = jax.random.fold_in(jax.random.key(pcfg.seed), 7000 + h)
            k_split, k_train = jax.random.split(key)
            train, held = data.split(k_split, pcfg.lep_val_frac)
            lcfg = LEPConfig(int(env.observation_size), int(env.action_size), h=h, hidden=pcfg.lep_hidden)
            params, hist = train_lep(k_train, lcfg, train, held, pcfg.lep_train_config())
            save_lep(path, params, lcfg, {**data.provenance, "training": summarize(hist)})
    model = load_lep(path, env=env)  # refuses a model for another action / observation size
    return model, {"path": str(path), "h": h, "stage": config.lep_stage}


# --------------------------------------------------------------------------- one group

def _lanes(config: CompareConfig, group: str):
    nv = len(config.values(group))
    lane = np.arange(nv * config.instances * config.seeds)
    return lane // (config.instances * config.seeds), (lane // config.seeds) % config.instances, lane % config.seeds


def instances(config: CompareConfig):
    env = envs.make(config.task)
    salt = lep_pipeline.TASK_SALT[config.task]
    keys = jax.random.split(jax.random.fold_in(jax.random.key(config.instance_seed), salt), config.instances)
    return jax.vmap(env.sample_params)(keys)


ACTION_NOISE_GROUPS = ("ddpg_gaussian", "ddpg_ou", "ddpg_pink")
"""DDPG groups whose lanes can share one program through ``exploration.make_switch``; so can the
DDPG + LEP groups (``lep_h<h>``) among themselves."""


def _is_lep(group: str) -> bool:
    return group.startswith("lep")


def families(config: CompareConfig, groups, merge: bool = False) -> list:
    """``groups`` (run order) as the programs that train them: tuples of group names. With ``merge``
    the DDPG action-noise groups among them form one program (``ACTION_NOISE_GROUPS``), and the DDPG +
    LEP groups another, else one each."""
    kinds = {"noise": [g for g in groups if g in ACTION_NOISE_GROUPS], "lep": [g for g in groups if _is_lep(g)]}
    out, placed = [], set()
    for g in groups:
        kind = "noise" if g in ACTION_NOISE_GROUPS else "lep" if _is_lep(g) else None
        if merge and kind and len(kinds[kind]) > 1:
            if kind not in placed:
                out.append(tuple(kinds[kind]))
                placed.add(kind)
        else:
            out.append((g,))
    return out


def _family_setup(config: CompareConfig, family: tuple, models: dict = None):
    """The setup of several groups as one DDPG program: a switch process over their processes, and the
    lanes of every group (each with the keys, instance and hyperparameters it has when run alone), in
    order. Action-noise groups (``models`` None), or DDPG + LEP groups (``models``: {group: LEPModel};
    every lane carries each branch's model, and runs its own)."""
    env = envs.make(config.task)
    if models is None:
        base = config.agent_config(family[0])
        procs = {g[5:]: ddpg.make_train(config.agent_config(g), env).noise for g in family}
        defaults, branch = None, {g: g[5:] for g in family}
        lane_kw = lambda g, v: {"sigma": v}  # noqa: E731
    else:
        base = config.agent_config(family[0], lep_config=models[family[0]].config)
        procs = {g: make_lep_noise(models[g].config) for g in family}
        defaults, branch = {g: {"model": models[g].params} for g in family}, {g: g for g in family}
        lane_kw = lambda g, v: {"scale": v}  # noqa: E731
    acfg = dataclasses.replace(base, exploration=exploration.make_switch(procs, defaults))
    keys, inst, hps, lanes = zip(*(
        _lane_args(config, g, [ddpg.make_hparams(acfg, noise={"branch": branch[g], **lane_kw(g, v)})
                               for v in config.values(g)])
        for g in family))
    cat = lambda *xs: jnp.concatenate(xs)  # noqa: E731
    trainer = ddpg.make_train(acfg, env)
    return ddpg, acfg, env, trainer, cat(*keys), jax.tree.map(cat, *inst), jax.tree.map(cat, *hps), list(lanes)


def _lane_args(config: CompareConfig, group: str, hps_per_value: list):
    """(keys, instances, hparams) stacked over the lanes of ``group``, and its (value, instance, seed)
    lane indices; ``hps_per_value``: the hyperparameters of each of the group's values."""
    v_of, i_of, s_of = _lanes(config, group)
    hp = jax.tree.map(lambda x: x[v_of], stack_params(hps_per_value))
    inst = jax.tree.map(lambda x: x[i_of], instances(config))
    pair_keys = jax.random.split(jax.random.key(config.seed), config.instances * config.seeds)
    return pair_keys[i_of * config.seeds + s_of], inst, hp, (v_of, i_of, s_of)


def _group_setup(config: CompareConfig, group: str, model=None):
    env = envs.make(config.task)
    acfg = config.agent_config(group, model.config if model is not None else None)
    agent = ppo if group == "ppo" else ddpg
    if group == "ppo":
        hps = [ppo.make_hparams(acfg)]
    elif model is not None:
        hps = [ddpg.make_hparams(acfg, noise={"model": model.params, "scale": v}) for v in config.values(group)]
    else:
        hps = [ddpg.make_hparams(acfg, noise={"sigma": v}) for v in config.values(group)]
    keys, inst, hp, lanes = _lane_args(config, group, hps)
    trainer = agent.make_train(acfg, env)
    return agent, acfg, env, trainer, keys, inst, hp, lanes


def lane_blocks(n_lanes: int, max_lanes: int) -> list:
    """``[(start, stop), ...]``: ``n_lanes`` lanes in the fewest blocks of at most ``max_lanes`` (0: one
    block), as equal as possible; every block is padded to the first one's size, so one program runs
    them all."""
    if not max_lanes or n_lanes <= max_lanes:
        return [(0, n_lanes)]
    n_blocks = -(-n_lanes // max_lanes)
    size = -(-n_lanes // n_blocks)
    return [(a, min(a + size, n_lanes)) for a in range(0, n_lanes, size)]


@dataclasses.dataclass
class _Prepared:
    """One program's setup (a group, or a family of groups) and its two lane-parallel programs (kept,
    so their jit caches are reused). ``lanes``: (value, instance, seed) of every lane; for a family a
    list of those, one per group, the groups' lanes concatenated in order. ``blocks``: the lane ranges
    run one after the other (``lane_blocks``; one block unless ``max_lanes`` splits the lanes)."""
    family: tuple
    agent: object
    acfg: object
    env: object
    trainer: object
    args: tuple  # (keys, instances, hparams), stacked over lanes
    lanes: list  # per group: its lanes' (value, instance, seed) indices
    init: sharding.LaneParallel
    chunk: sharding.LaneParallel
    blocks: list = None
    compiled: concurrent.futures.Future = None  # set by _precompile

    @property
    def n_lanes(self) -> int:
        return sum(len(v_of) for v_of, _, _ in self.lanes)

    def block_args(self, k: int) -> tuple:
        """(keys, instances, hparams) of block ``k``, padded to the block size with copies of its first lane."""
        if len(self.blocks) == 1:
            return self.args
        a, b = self.blocks[k]
        idx = np.concatenate([np.arange(a, b), np.full((self.blocks[0][1] - self.blocks[0][0]) - (b - a), a)])
        return jax.tree.map(lambda x: x[idx], self.args)


def _prepare(config: CompareConfig, group, model=None) -> _Prepared:
    """``group``: a group name, or a tuple of them (a family: several action-noise groups, or several
    DDPG + LEP groups, one program). ``model``: the LEPModel of a DDPG + LEP group; for a family of
    them {group: LEPModel}."""
    family = (group,) if isinstance(group, str) else tuple(group)
    if len(family) > 1:
        noise = model is None and all(g in ACTION_NOISE_GROUPS for g in family)
        lep = all(_is_lep(g) for g in family) and isinstance(model, dict) and set(family) <= set(model)
        if not (noise or lep):
            raise ValueError(
                f"compare: only DDPG action-noise groups {ACTION_NOISE_GROUPS}, or DDPG + LEP groups with a "
                f"model each, share a program, got {family}")
        agent, acfg, env, trainer, keys, inst, hp, lanes = _family_setup(config, family, model if lep else None)
    else:
        agent, acfg, env, trainer, keys, inst, hp, lanes = _group_setup(config, family[0], model)
        lanes = [lanes]
    init = sharding.lane_parallel(trainer.init, keep_padded=False)
    chunk = sharding.lane_parallel(trainer.train_chunk, static_argnums=1, keep_padded=False)
    p = _Prepared(family, agent, acfg, env, trainer, (keys, inst, hp), lanes, init, chunk)
    p.blocks = lane_blocks(p.n_lanes, config.max_lanes)
    return p


def _n_cycles(config, acfg):
    return config.chunk_evals * acfg.cycles_per_eval


def _precompile(config: CompareConfig, prepared: list, workers: int = COMPILE_WORKERS) -> None:
    """Trace (one background thread) and compile (``workers`` threads) the init and chunk programs of
    every ``_Prepared`` in order; each gets a ``compiled`` Future that is done when both are. One
    device only: lowering from abstract shapes matches the unsharded call (tested)."""
    if not prepared or prepared[0].init.n_devices > 1:
        return
    pool = concurrent.futures.ThreadPoolExecutor(max(1, workers), thread_name_prefix="lepjax-compile")
    for p in prepared:
        p.compiled = concurrent.futures.Future()

    def compile_all(p, lowered):
        try:
            for lw in lowered:
                lw.compile()
            p.compiled.set_result(True)
        except BaseException as e:  # noqa: BLE001  (the run then compiles, and raises, itself)
            p.compiled.set_exception(e)

    def trace_all():
        for p in prepared:
            try:
                args = p.block_args(0)  # every block has its shapes
                lowered = [p.init.lower(*args)]  # on the arguments as the call places them
                placed = lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=p.chunk.sharding)  # noqa: E731
                state = jax.tree.map(placed, jax.eval_shape(p.init.jitted, *args))
                lowered.append(p.chunk.jitted.lower(state, _n_cycles(config, p.acfg)))
            except BaseException as e:  # noqa: BLE001  (the run then compiles, and raises, itself)
                p.compiled.set_exception(e)
                continue
            pool.submit(compile_all, p, lowered)
        pool.shutdown(wait=False)

    threading.Thread(target=trace_all, name="lepjax-trace", daemon=True).start()


def _device_memory_limit():
    """The smallest ``bytes_limit`` of the visible devices, or None where the backend reports none (CPU)."""
    limits = [m["bytes_limit"] for m in sharding.device_summary()["memory"] if m and "bytes_limit" in m]
    return min(limits) if limits else None


def check_memory(name: str, p: _Prepared, state_shape) -> int:
    """The bytes per device of one block's train state; ValueError naming the program, its lanes and the
    ``max_lanes`` that would fit, if that exceeds ``MEMORY_FRACTION`` of a device's memory limit."""
    total = tree_bytes(state_shape)
    per_device = -(-total // p.init.n_devices)
    limit = _device_memory_limit()
    if limit is not None and per_device > MEMORY_FRACTION * limit:
        size = p.blocks[0][1] - p.blocks[0][0]
        fit = int(MEMORY_FRACTION * limit * p.init.n_devices // (total / size))
        raise ValueError(
            f"compare: program {name} ({p.n_lanes} lanes, blocks of {size}) needs {total / 2**30:.1f} GiB of "
            f"train state, {per_device / 2**30:.1f} GiB per device, over {MEMORY_FRACTION:.0%} of the "
            f"{limit / 2**30:.1f} GiB device limit; set max_lanes <= {max(fit, 1)} (--set max_lanes=N), "
            "a smaller ddpg_replay, or use more devices")
    return per_device


def _run_block(config, run_dir, p, k, tag, budget, verbose):
    """Train block ``k`` of ``p`` from its checkpoint ``ckpt/<tag>`` for at most ``budget`` chunks (None:
    all). Returns (final state or None if unfinished, chunks run in this call, seconds the block's
    chunks took in all calls so far)."""
    init, chunk = p.init, p.chunk
    args = p.block_args(k)
    n_cycles, n_chunks = _n_cycles(config, p.acfg), p.acfg.n_evals // config.chunk_evals
    ckpt, ckpt_meta = run_dir / "ckpt" / f"{tag}.npz", run_dir / "ckpt" / f"{tag}.json"
    check_memory(tag, p, jax.eval_shape(init.jitted, *args))
    done, train_s = 0, 0.0
    if ckpt_meta.exists():
        meta = json.loads(ckpt_meta.read_text())
        like = init(*args)  # the template (typed keys need real arrays, not eval_shape)
        state, done = common.load_state(ckpt, like), int(meta["chunks_done"])
        train_s = float(meta.get("train_s", 0.0))
        if verbose:
            print(f"[{tag}] resuming after chunk {done}/{n_chunks}", flush=True)
    else:
        state = init(*args)
    a, b = p.blocks[k]
    todo = n_chunks - done if budget is None else min(n_chunks - done, budget)
    for _ in lep_pipeline._progress(range(todo), todo, f"{config.fig} {tag} ({b - a} lanes)", verbose):
        t0 = time.perf_counter()
        state, _ = chunk(state, n_cycles)
        jax.block_until_ready(state)
        train_s += time.perf_counter() - t0
        done += 1
        common.save_state(ckpt, state)
        atomic_write_text(ckpt_meta, json.dumps({"chunks_done": done, "n_chunks": n_chunks, "train_s": train_s}))
    return (state if done == n_chunks else None), todo, train_s


def update_timings(run_dir, change) -> None:
    """``change(doc)`` applied to ``run_dir/timings.json`` ({"programs": {...}, "calls": [...]}, created
    if absent), written back atomically (``lepjax bench runs`` reads it)."""
    path = Path(run_dir) / "timings.json"
    doc = json.loads(path.read_text()) if path.exists() else {"format": TIMINGS_FORMAT, "programs": {}, "calls": []}
    change(doc)
    atomic_write_text(path, json.dumps(doc, indent=1))


def _record_timing(run_dir: Path, name: str, **fields) -> None:
    """Update program ``name``'s entry of ``run_dir/timings.json``: numbers under ``add`` are summed with
    the stored ones (seconds over resumed calls), the rest set."""
    add = fields.pop("add", {})

    def change(doc):
        entry = doc["programs"].setdefault(name, {})
        for key, value in add.items():
            entry[key] = entry.get(key, 0) + value
        entry.update(fields)

    update_timings(run_dir, change)


def run_group(config: CompareConfig, run_dir: Path, group, *, model=None, max_chunks=None, verbose=True,
              prepared: _Prepared = None):
    """Train one group, or a family of groups as one program (a tuple of names, ``families``), resuming
    from its checkpoint; write ``groups/<group>.npz`` for each. ``max_chunks``: stop after that many
    chunks in this call (as an interruption would), leaving the checkpoint. ``prepared``: its setup
    from ``_prepare`` (possibly compiling in the background). With several lane blocks (``max_lanes``)
    each block has its own checkpoint (``ckpt/<name>.block<k>``); a finished block keeps its curves and
    params there until the last one is done. Returns True when it is finished."""
    family = (group,) if isinstance(group, str) else tuple(group)
    outs = [run_dir / "groups" / f"{g}.npz" for g in family]
    if all(o.exists() for o in outs):
        return True
    if any(o.exists() for o in outs):
        raise ValueError(f"compare: family {family} is partly finished in {run_dir}; run its other groups alone")
    p = _prepare(config, family, model) if prepared is None else prepared
    name = "+".join(family)
    t_wait = time.perf_counter()
    if p.compiled is not None:
        try:
            p.compiled.result()
        except BaseException:  # noqa: BLE001  (compiled again below, where the error surfaces)
            pass
    _record_timing(run_dir, name, groups=list(family), lanes=p.n_lanes, blocks=len(p.blocks),
                   env_steps_per_lane=p.acfg.total_steps, status="running",
                   add={"compile_wait_s": time.perf_counter() - t_wait, "calls": 1})
    tags = [name] if len(p.blocks) == 1 else [f"{name}.block{k}" for k in range(len(p.blocks))]
    budget, seconds = max_chunks, 0.0
    curves, params = [], []
    for k, tag in enumerate(tags):
        done_path, params_path = run_dir / "ckpt" / f"{tag}.done.npz", run_dir / "ckpt" / f"{tag}.params.npz"
        if done_path.exists():  # a finished block of several
            like = p.agent.params_of(jax.eval_shape(p.init.jitted, *p.block_args(k)))
            params.append(common.load_state(params_path, like))
            with np.load(done_path) as f:
                curves.append(f["curve"])
                seconds += float(f["train_s"]) if "train_s" in f.files else 0.0
            continue
        if budget is not None and budget <= 0:
            return False
        state, ran, block_s = _run_block(config, run_dir, p, k, tag, budget, verbose)
        budget = None if budget is None else budget - ran
        if state is None:
            return False
        seconds += block_s
        a, b = p.blocks[k]
        curve = np.asarray(state.curve, np.float64)[: b - a] / p.env.episode_length
        par = p.agent.params_of(state)  # padded to the block size, like a loaded block's
        if len(tags) > 1:  # keep the block's results, then drop its checkpoint
            common.save_state(params_path, par)
            buf = io.BytesIO()
            np.savez(buf, curve=curve, train_s=block_s)
            atomic_write_bytes(done_path, buf.getvalue())
            (run_dir / "ckpt" / f"{tag}.npz").unlink(missing_ok=True)
            (run_dir / "ckpt" / f"{tag}.json").unlink(missing_ok=True)
        curves.append(curve)
        params.append(par)
        del state
    curve = np.concatenate(curves)
    params = jax.tree.map(lambda *xs: jnp.concatenate([x[: b - a] for x, (a, b) in zip(xs, p.blocks)]), *params)
    mem = sharding.peak_memory()
    _record_timing(run_dir, name, status="done", train_s=seconds,
                   env_steps_per_s=p.n_lanes * p.acfg.total_steps / max(seconds, 1e-9),
                   device_peak_bytes=mem["device_peak_bytes"], host_peak_rss_bytes=mem["host_peak_rss_bytes"])
    a = 0
    for g, out, (v_of, i_of, s_of) in zip(family, outs, p.lanes):
        b = a + len(v_of)
        buf = io.BytesIO()
        np.savez(buf, curve=curve[a:b], eval_steps=p.trainer.eval_steps, values=np.asarray(config.values(g)),
                 lane_value=v_of, lane_instance=i_of, lane_seed=s_of, threshold=envs.threshold(config.task),
                 seconds=seconds, program="+".join(family), blocks=np.asarray(p.blocks))
        common.save_state(run_dir / "groups" / f"{g}_params.npz", jax.tree.map(lambda x: x[a:b], params))
        atomic_write_bytes(out, buf.getvalue())  # after its params: the npz marks the group finished
        a = b
    for tag in tags:
        for suffix in (".npz", ".json", ".done.npz", ".params.npz"):
            (run_dir / "ckpt" / f"{tag}{suffix}").unlink(missing_ok=True)
    return True


def run(config: CompareConfig, run_dir, *, max_chunks=None, verbose=True, merge: bool = False,
        pipeline_dir=None) -> dict:
    """Every group of ``config`` into ``run_dir`` (resumable; a run_dir holds one config: another one
    raises). ``merge``: the unfinished DDPG action-noise groups train as one program, and the DDPG +
    LEP groups as another (``families``; the same computation per lane, rounding aside: see the
    module docstring). ``pipeline_dir``: where the continuous-learning pipeline runs (``lep_model``;
    figures that share it train it once). Returns
    {"finished": bool, "groups": {name: finished}}."""
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if cfg_path.exists():
        old, new = json.loads(cfg_path.read_text())["config"], json.loads(json.dumps(config.to_dict()))
        old = {**LATER_FIELDS, **old}  # a run stored before a field existed ran with its default
        if old != new:
            diff = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))
            raise ValueError(f"compare: {run_dir} holds a run of another config (fields {diff} differ); "
                             "use another directory")
    status, leps, models = {}, {}, {}
    todo = [g for g in config.groups() if not (run_dir / "groups" / f"{g}.npz").exists()]
    progs = families(config, todo, merge)
    # programs without an LEP compile while the pipeline (and the LEPs) are trained; then the LEP groups
    prepared = {f: _prepare(config, f) for f in progs if not _is_lep(f[0])}
    _precompile(config, list(prepared.values()))
    for group in config.groups():
        if _is_lep(group):
            models[group], leps[group] = lep_model(config, run_dir, int(group[5:]), verbose, pipeline_dir)
    if not cfg_path.exists():
        _write_config(config, cfg_path, leps, progs)
    lep_groups = {f: _prepare(config, f, {g: models[g] for g in f} if len(f) > 1 else models[f[0]])
                  for f in progs if _is_lep(f[0])}
    _precompile(config, list(lep_groups.values()))
    prepared.update(lep_groups)
    for group in config.groups():
        if group not in todo:
            status[group] = True
    for fam in progs:
        ok = run_group(config, run_dir, fam, max_chunks=max_chunks, verbose=verbose, prepared=prepared[fam])
        status.update({g: ok for g in fam})
        if max_chunks is not None and not ok:
            break
    _write_config(config, cfg_path, leps, progs)
    return {"finished": all(status.get(g, False) for g in config.groups()), "groups": status}


def _write_config(config, path, leps, programs=()):
    meta = run_metadata(config.to_dict())
    meta.update(format=FORMAT, seeds={"seed": config.seed, "instance_seed": config.instance_seed}, leps=leps,
                devices=sharding.device_summary()["device_count"], programs=["+".join(f) for f in programs])
    atomic_write_text(path, json.dumps(meta, indent=1, default=str))


def load_groups(run_dir) -> dict:
    """{group: dict of arrays} of the finished groups in ``run_dir``."""
    out = {}
    for p in sorted((Path(run_dir) / "groups").glob("*.npz")):
        if p.stem.endswith("_params"):
            continue
        with np.load(p) as f:
            out[p.stem] = {k: f[k] for k in f.files}
    return out


__all__ = ["CompareConfig", "preset", "run", "run_group", "families", "lep_model", "instances", "load_groups",
           "FIG_TASK", "SIGMA_GRID", "H_GRID", "ACTION_NOISE_GROUPS"]
