"""The units of a campaign: each one program, run from start to finish, whose outputs are small.

  train   DDPG or PPO lanes (``lepjax.experiments.lanes.Lane``) of any tasks as one vmapped program
          (the multi-task KUKA env when the lanes' tasks differ). ``program`` says how they explore:
          "noise" (a switch over the action-noise families of its lanes, each lane its own family
          and sigma), "lep" (every lane its own LEP model and window h, from the LEP units it
          depends on), "param_noise", or "ppo". Outputs: ``curves.npz`` (noise-free curves, raw and
          normalised by each lane's episode length; DDPG's exploration statistics per curve period)
          and, for pipeline lanes, ``params.npz`` (their final acting params: what an LEP unit needs).
  lep     the continuous-learning pipeline's LEP step (``lepjax.experiments.lep_units``): the pipeline
          policies of its source units are selected (solved their instance), rolled out noise-free,
          and one LEP is trained per window h on their trajectories. Outputs: ``lep_h<h>.npz``
          (``lepjax.lep.save_lep``, the data's provenance inside) and the record's selection,
          training and held-out NLL per data source.

``run(config, unit, units_root, ...)`` writes the unit into ``units_root/<name>/`` atomically
(``lepjax.runtime.records.unit_dir``): a unit cut short leaves nothing behind.
"""
import dataclasses
import hashlib
import json
import time

import jax
import numpy as np

from lepjax import envs, exploration, lep
from lepjax.agents import common, ddpg, ppo
from lepjax.experiments import configs as K
from lepjax.experiments import lanes as LN
from lepjax.io import run_metadata, save_npz
from lepjax.pytree import tree_bytes
from lepjax.runtime import records, sharding
from lepjax.runtime.programs import Registry, compiler_options

FORMAT = "lepjax.experiments.unit/1"
MEMORY_FRACTION = 0.9
"""A program whose train state needs more than this fraction of a device's memory is refused before it
starts (ours: XLA needs the rest for temporaries)."""


@dataclasses.dataclass(frozen=True)
class Unit:
    """name; kind "train" or "lep"; program (train: "noise", "lep", "param_noise", "ppo"; lep: "lep1",
    "lep2"); lanes: train lanes (a tuple of ``Lane``); deps: names of the units whose outputs it reads
    (lep: the train units holding its policies; train "lep": the LEP units); est_s: estimated GPU
    seconds (``costs.estimate_s``); digest: of its spec and its inputs' digests (set by the plan)."""

    name: str
    kind: str
    program: str
    lanes: tuple = ()
    deps: tuple = ()
    est_s: float = 0.0
    digest: str = ""

    @property
    def agent(self) -> str:
        return "ppo" if self.program == "ppo" else "ddpg" if self.kind == "train" else ""

    @property
    def agent_preset(self) -> str:
        presets = {ln.agent for ln in self.lanes}
        return presets.pop() if len(presets) == 1 else ""

    @property
    def tasks(self) -> tuple:
        return tuple(sorted({ln.task for ln in self.lanes}))


def spec(config: K.CampaignConfig, unit: Unit) -> dict:
    """Everything that determines the unit's outputs (its digest's content, without its inputs')."""
    c = config
    common_fields = {"seed": c.seed, "instance_seed": c.instance_seed, "pipe_instance_seed": c.pipe_instance_seed,
                     "eval_every": c.eval_every, "eval_episodes": c.eval_episodes}
    if unit.kind == "lep":
        fields = ("rollout_episodes", "solved_only", "min_policies", "lep_hidden", "lep_steps",
                  "lep_eval_every", "lep_batch", "lep_lr", "lep_val_frac", "lep_val_windows")
        return {"kind": "lep", "program": unit.program, "hs": list(c.lep_hs()), **common_fields,
                **{f: getattr(c, f) for f in fields}, "fallback_unsolved": unit.program in c.fallback_unsolved}
    steps = sorted({LN.steps_of(c, ln) for ln in unit.lanes})
    out = {"kind": "train", "program": unit.program, "steps": steps, **common_fields,
           "lanes": [ln.to_json() for ln in unit.lanes]}
    if unit.program == "ppo":
        out.update({f: getattr(c, f) for f in ("ppo_num_envs", "ppo_n_steps", "ppo_minibatches", "ppo_epochs")})
    else:
        out.update({f: getattr(c, f) for f in ("ddpg_num_envs", "ddpg_train_steps", "ddpg_batch_size", "replay_dtype")},
                   replay_capacity=c.replay_capacity(steps[0]))
        if unit.program == "lep":
            out.update(lep_scale=c.lep_scale, lep_hidden=c.lep_hidden)
        if unit.agent_preset == "lillicrap" and c.lillicrap_set:
            out.update(lillicrap_set=list(c.lillicrap_set))
        if unit.program == "param_noise":  # when the acting copies are drawn afresh (lepjax.agents.ddpg)
            out.update(param_noise_perturb="cycle start" if c.ddpg_num_envs > 1 else "episode start")
    return out


def digest(config: K.CampaignConfig, unit: Unit, dep_digests: dict) -> str:
    doc = {"spec": spec(config, unit), "inputs": {d: dep_digests[d] for d in unit.deps}}
    return hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- train units

def env_for(tasks) -> object:
    """One task's env, or the multi-task KUKA env for lanes of several tasks."""
    tasks = tuple(sorted(set(tasks)))
    return envs.make(tasks[0]) if len(tasks) == 1 else envs.make("kuka")


def _noise_branches(unit: Unit) -> tuple:
    return tuple(f for f in LN.FAMILIES if any(ln.method == f for ln in unit.lanes))


def agent_config(config: K.CampaignConfig, unit: Unit, env, lep_config=None):
    """The DDPG / PPO config shared by the unit's lanes."""
    c = config
    steps = LN.steps_of(c, unit.lanes[0])
    grid = dict(total_steps=steps, eval_every=c.eval_every, eval_episodes=c.eval_episodes)
    if unit.program == "ppo":
        return ppo.make_config("baselines", n_steps=c.ppo_n_steps, num_envs=c.ppo_num_envs,
                               n_minibatches=c.ppo_minibatches, n_epochs=c.ppo_epochs, **grid)
    if unit.program == "noise":
        base = ddpg.make_config(unit.agent_preset, exploration="gaussian")
        procs = {f: ddpg.make_train(dataclasses.replace(base, exploration=f), env).noise for f in _noise_branches(unit)}
        process = exploration.make_switch(procs)
    elif unit.program == "lep":
        process = lep.make_lep_noise(lep_config)
    else:
        process = "param_noise"
    changes = c.lillicrap_changes()[0] if unit.agent_preset == "lillicrap" else {}
    return ddpg.make_config(unit.agent_preset, exploration=process, num_envs=c.ddpg_num_envs,
                            train_steps=c.ddpg_train_steps, batch_size=c.ddpg_batch_size,
                            replay_capacity=c.replay_capacity(steps), replay_dtype=c.replay_dtype, **grid, **changes)


def lep_unit(unit: Unit, stage: str) -> str:
    """The name of the LEP unit (program ``stage``: "lep1" / "lep2") among ``unit``'s inputs."""
    names = [d for d in unit.deps if d.rsplit("-", 1)[-1] == stage]
    if len(names) != 1:
        raise ValueError(f"unit {unit.name}: needs exactly one {stage} unit among its inputs {list(unit.deps)}")
    return names[0]


def _lep_models(units_root, unit: Unit) -> dict:
    """{(lep stage, h): LEPModel} of the unit's lanes, from the LEP units it depends on."""
    models = {}
    for ln in unit.lanes:
        key = (ln.lep, int(ln.value))
        if key not in models:
            src = lep_unit(unit, ln.lep)
            path = units_root / src / f"lep_h{int(ln.value)}.npz"
            if not path.exists():
                raise records.BadFile(f"unit {unit.name} needs {path}, which unit {src} did not write; "
                                      f"delete {units_root / src} and rerun the campaign")
            models[key] = lep.load_lep(path)
    return models


@dataclasses.dataclass
class TrainProgram:
    """A train unit made ready: its agent, env, trainer, stacked lane arguments and lane-parallel
    programs (``init``, ``chunk``)."""

    unit: Unit
    agent: object
    acfg: object
    env: object
    trainer: object
    args: tuple  # (keys, env params, hparams), stacked over the lanes
    init: sharding.LaneParallel
    chunk: sharding.LaneParallel
    n_cycles: int
    n_chunks: int

    def lower_specs(self):
        """[(key, lower)] of its two programs (``program_keys``), for ``Registry.precompile`` (one device
        only)."""
        init_key, chunk_key = program_keys(self.unit)

        def lower_chunk():
            placed = lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=self.chunk.sharding)  # noqa: E731
            state = jax.tree.map(placed, jax.eval_shape(self.init.jitted, *self.args))
            return self.chunk.jitted.lower(state, self.n_cycles)

        return [(init_key, lambda: self.init.lower(*self.args)), (chunk_key, lower_chunk)]


def program_keys(unit: Unit) -> tuple:
    """The ``Registry`` keys of a train unit's two programs (init, train chunk)."""
    return tuple((unit.name, unit.digest, what) for what in ("init", "train chunk"))


def prepare_train(config: K.CampaignConfig, unit: Unit, units_root, *, shapes_only: bool = False) -> TrainProgram:
    """The unit's ``TrainProgram``. ``shapes_only``: for compiling ahead of its inputs (an LEP unit
    before its LEP units ran): untrained LEPs of the config's sizes stand in for them; the programs
    compiled from it serve the real run (the LEP params are arguments, not constants)."""
    lanes = list(unit.lanes)
    env = env_for(unit.tasks)
    lep_config, models = None, {}
    if unit.program == "lep" and shapes_only:
        like = lep.LEPConfig(int(env.observation_size), int(env.action_size), h=1, hidden=config.lep_hidden)
        models = {(ln.lep, int(ln.value)): lep.LEPModel(lep.init_model(jax.random.key(0), like), like, {})
                  for ln in lanes}
        lep_config = like
    elif unit.program == "lep":
        models = _lep_models(units_root, unit)
        first = next(iter(models.values())).config
        for m in models.values():
            lep.check_compatible(m, env)
            if (m.config.hidden, m.config.obs_size, m.config.act_size) != (first.hidden, first.obs_size, first.act_size):
                raise ValueError(f"unit {unit.name}: its LEPs differ in size ({m.config} vs {first})")
        lep_config = first
    acfg = agent_config(config, unit, env, lep_config)
    agent = ppo if unit.program == "ppo" else ddpg
    if unit.program == "ppo":
        one = ppo.make_hparams(acfg)
        hps = exploration.stack_params([one] * len(lanes))
    else:
        per = []
        changes = config.lillicrap_changes()[1] if unit.agent_preset == "lillicrap" else {}
        for ln in lanes:
            if unit.program == "noise":
                noise = {"branch": ln.method, "sigma": ln.value}
            elif unit.program == "lep":
                noise = {"model": models[(ln.lep, int(ln.value))].params, "scale": config.lep_scale,
                         "period": int(ln.value)}
            else:
                noise = {"sigma": ln.value}
            per.append(ddpg.make_hparams(acfg, noise=noise, **changes))
        hps = exploration.stack_params(per)
    keys = LN.lane_keys(config, lanes)
    inst = LN.instance_params(config, lanes)
    trainer = agent.make_train(acfg, env)
    init = sharding.lane_parallel(trainer.init)
    donate = () if jax.default_backend() == "cpu" else (0,)  # XLA:CPU ignores donation (and warns)
    chunk = sharding.lane_parallel(trainer.train_chunk, static_argnums=1, donate_argnums=donate)
    n_cycles = config.chunk_evals * acfg.cycles_per_eval
    return TrainProgram(unit, agent, acfg, env, trainer, (keys, inst, hps), init, chunk, n_cycles,
                        acfg.n_evals // config.chunk_evals)


def check_memory(tp: TrainProgram) -> int:
    """The train state's bytes per device; ValueError naming the unit and what to do if it exceeds
    ``MEMORY_FRACTION`` of a device's memory."""
    total = tree_bytes(jax.eval_shape(tp.init.jitted, *tp.args))
    per_device = -(-total // tp.init.n_devices)
    limit = sharding.device_memory_limit()
    if limit is not None and per_device > MEMORY_FRACTION * limit:
        n = len(tp.unit.lanes)
        fit = int(MEMORY_FRACTION * limit * tp.init.n_devices // (total / n))
        raise ValueError(
            f"unit {tp.unit.name}: {n} lanes need {total / 2**30:.1f} GiB of train state, {per_device / 2**30:.1f} "
            f"GiB per device, over {MEMORY_FRACTION:.0%} of the {limit / 2**30:.1f} GiB device limit; plan with "
            f"--set unit_lanes={max(fit, 1)} (or a smaller ddpg_replay / replay_dtype=float16), or use more devices")
    return per_device


class Cancelled(BaseException):
    """A unit stopped between two chunks because its campaign was interrupted (``run``'s ``stop``)."""


def run_train(config: K.CampaignConfig, tp: TrainProgram, out, registry: Registry, progress=None,
              stop=None) -> dict:
    """Train every lane of ``tp`` to the end; write curves.npz (and params.npz) into ``out``; return
    the record's counts and timings. ``stop``: a ``threading.Event``; once set, ``Cancelled`` is raised
    at the next chunk."""
    unit, lanes = tp.unit, list(tp.unit.lanes)
    state_bytes = check_memory(tp)
    t0 = time.perf_counter()
    if tp.init.n_devices == 1:
        (k_init, lower_init), (k_chunk, lower_chunk) = tp.lower_specs()
        init_p, chunk_p = registry.get(k_init, lower_init), registry.get(k_chunk, lower_chunk)
        state = init_p(*tp.args)
    else:  # sharded programs compile at their first call
        chunk_p = lambda s, n: tp.chunk(s, n)  # noqa: E731
        state = tp.init(*tp.args)
    compile_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    chunks = range(tp.n_chunks) if progress is None else progress.training(f"{unit.name} ({len(lanes)} lanes)",
                                                                           tp.n_chunks)
    for _ in chunks:
        if stop is not None and stop.is_set():
            raise Cancelled(unit.name)
        state, _ = (chunk_p(state) if tp.init.n_devices == 1 else chunk_p(state, tp.n_cycles))
        jax.block_until_ready(state)
    train_s = time.perf_counter() - t1
    lengths = LN.episode_lengths(lanes).astype(np.float64)
    curve = np.asarray(state.curve)  # the program's float32, stored as it is (the .npz is committed)
    curve_n = curve / lengths[:, None]
    thr = np.asarray([envs.threshold(ln.task) for ln in lanes])
    arrays = {"curve": curve, "curve_normalised": curve_n, "eval_steps": np.asarray(tp.trainer.eval_steps),
              "threshold": thr, "episode_length": lengths, "final_normalised": curve_n[:, -1],
              "solved": curve_n[:, -1] >= thr}
    if tp.agent is ddpg:
        arrays["explore"] = np.asarray(state.explore)  # (L, n_evals, 4, act) float32 sums per period
    save_npz(out / "curves.npz", **arrays)
    keep = [j for j, ln in enumerate(lanes) if ln.is_pipeline]
    if keep:
        params = jax.tree.map(lambda x: x[np.asarray(keep)], tp.agent.params_of(state))
        common.save_state(out / "params.npz", params)
    mem = sharding.peak_memory()
    steps = int(np.asarray(state.env_steps).reshape(-1)[0])
    return {"lanes": len(lanes), "env_steps_per_lane": steps, "params_lanes": keep,
            "timings": {"compile_s": compile_s, "train_s": train_s,
                        "env_steps_per_s": len(lanes) * steps / max(train_s, 1e-9)},
            "memory": {"state_bytes_per_device": state_bytes, **mem},
            "solved_fraction": float(np.mean(arrays["solved"])),
            "final_normalised_mean": float(np.mean(curve_n[:, -1]))}


# --------------------------------------------------------------------------- one unit, start to finish

def run(config: K.CampaignConfig, unit: Unit, units_root, *, sources=(), registry: Registry = None, progress=None,
        prepared: TrainProgram = None, verbose: bool = False, worker: str = "", stop=None) -> dict:
    """Run ``unit`` and write it into ``units_root/<name>/`` atomically; returns its record.
    ``sources``: for a lep unit, the train ``Unit`` objects it reads policies from; ``stop``: see
    ``run_train`` (a cancelled unit leaves nothing behind)."""
    if registry is None:
        registry = Registry(compiler_options(jax.default_backend(), config.cpu_fast_compile))
    t0 = time.perf_counter()
    # the commit and device as the unit starts (what runs), and beside XLA_FLAGS how its programs compile
    meta = {**run_metadata({"preset": config.preset}), "compiler_options": dict(registry.options)}
    record = {"format": FORMAT, "name": unit.name, "kind": unit.kind, "program": unit.program, "digest": unit.digest,
              "deps": list(unit.deps), "lanes": [ln.to_json() for ln in unit.lanes], "spec": spec(config, unit),
              "devices": sharding.device_summary()["device_count"], "worker": worker, "start_unix_s": time.time()}
    with records.unit_dir(units_root, unit.name, record) as tmp:
        if unit.kind == "train":
            tp = prepared if prepared is not None else prepare_train(config, unit, units_root)
            record["counts"] = run_train(config, tp, tmp, registry, progress, stop)
        else:
            from lepjax.experiments import lep_units  # noqa: PLC0415 (it imports this module)

            record["counts"] = lep_units.run_lep(config, unit, list(sources), units_root, tmp, verbose)
        record["wall_s"] = time.perf_counter() - t0
        record["end_unix_s"] = time.time()
        record.update(meta)
    return record


__all__ = ["Cancelled", "Unit", "TrainProgram", "program_keys", "spec", "digest", "prepare_train", "run_train", "run",
           "check_memory", "agent_config", "env_for"]
