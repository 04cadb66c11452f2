"""The units of a campaign: each one program, run from start to finish, whose outputs are small.

  train   DDPG or PPO lanes (``lepjax.experiments.lanes.Lane``) of any tasks as one vmapped program
          (the multi-task KUKA env when the lanes' tasks differ). ``program`` says how they explore:
          "noise" (a switch over the action-noise families of its lanes, each lane its own family
          and sigma), "lep" (every lane its own LEP model and window h, from the LEP units it
          depends on), "param_noise", or "ppo". Outputs: ``curves.npz`` (noise-free curves, raw and
          normalised by each lane's episode length; DDPG's exploration statistics per curve period)
          and, for pipeline lanes, ``params.npz`` (their final acting params: what an LEP unit needs).
  lep     the continuous-learning pipeline's LEP step: the pipeline policies of its source units are
          selected (solved their instance), rolled out noise-free, and one LEP is trained per window
          h on their trajectories. Outputs: ``lep_h<h>.npz`` (``lepjax.lep.save_lep``, the data's
          provenance inside) and the record's selection, training and held-out NLL per data source.

``run(config, unit, units_root, ...)`` writes the unit into ``units_root/<name>/`` atomically
(``lepjax.runtime.records.unit_dir``): a unit cut short leaves nothing behind.
"""
import dataclasses
import hashlib
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from lepjax import envs, exploration, lep, normalize
from lepjax.agents import common, ddpg, ppo
from lepjax.envs import kuka_constants as C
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
LEP_SEED_SALT = {"lep1": 501, "lep2": 502}  # the LEP units' keys: fold_in(key(seed), salt)
LEP_SOURCE = {"reach": "ppo:reach", "force": "ddpg+lep1:force", "circle": "ddpg+lep1:circle"}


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
    return ddpg.make_config(unit.agent_preset, exploration=process, num_envs=c.ddpg_num_envs,
                            train_steps=c.ddpg_train_steps, batch_size=c.ddpg_batch_size,
                            replay_capacity=c.replay_capacity(steps), replay_dtype=c.replay_dtype, **grid)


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
        for ln in lanes:
            if unit.program == "noise":
                noise = {"branch": ln.method, "sigma": ln.value}
            elif unit.program == "lep":
                noise = {"model": models[(ln.lep, int(ln.value))].params, "scale": config.lep_scale,
                         "period": int(ln.value)}
            else:
                noise = {"sigma": ln.value}
            per.append(ddpg.make_hparams(acfg, noise=noise))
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


# --------------------------------------------------------------------------- policies of a train unit

def params_template(config: K.CampaignConfig, unit: Unit, n: int):
    """Shapes of the stacked acting params of ``n`` lanes of train unit ``unit``."""
    env = env_for(unit.tasks)
    k = jax.random.key(0)
    obs, act = int(env.observation_size), int(env.action_size)
    if unit.program == "ppo":
        cfg = agent_config(config, unit, env)
        one = jax.eval_shape(lambda: ppo.PPOParams(ppo.policy_init(k, cfg, obs, act), ppo.value_init(k, cfg, obs),
                                                   normalize.init((obs,), normalize.PPO_RMS_EPSILON)))
        return jax.tree.map(lambda x: jax.ShapeDtypeStruct((n,) + x.shape, x.dtype), one)
    cfg = ddpg.make_config(unit.agent_preset or "baselines", exploration="gaussian")
    one = jax.eval_shape(lambda: ddpg.DDPGParams(ddpg.actor_init(k, cfg, obs, act), ddpg.critic_init(k, cfg, obs, act),
                                                 normalize.init((obs,), normalize.DDPG_RMS_EPSILON)))
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct((n,) + x.shape, x.dtype), one)


def load_policies(config: K.CampaignConfig, units_root, unit: Unit) -> dict:
    """The pipeline policies a finished train unit saved: {"lanes": [Lane], "params": stacked acting
    params, "act": act(params_of_one, obs), "final_normalised": (n,)}."""
    d = units_root / unit.name
    rec = records.read_record(units_root, unit.name)
    keep = rec["counts"]["params_lanes"]
    like = params_template(config, unit, len(keep))
    try:
        params = common.load_state(d / "params.npz", like)
    except (OSError, ValueError) as e:
        raise records.BadFile(f"policies {d / 'params.npz'} are unreadable ({e}); delete {d} and rerun the campaign") from None
    curves = records.load_npz(d / "curves.npz", "curves", fix=f"delete {d} and rerun the campaign")
    lanes = [unit.lanes[j] for j in keep]
    env = env_for(unit.tasks)
    if unit.program == "ppo":
        act = ppo.make_train(agent_config(config, unit, env), env).act
    else:
        act = ddpg.make_train(ddpg.make_config(unit.agent_preset or "baselines", exploration="gaussian"), env).act
    return {"lanes": lanes, "params": params, "act": act, "final_normalised": curves["final_normalised"][np.asarray(keep)]}


# --------------------------------------------------------------------------- lep units

def _select(final: np.ndarray, thr: float, config: K.CampaignConfig, stage: str, who: str):
    """Indices of the policies whose trajectories count for LEP ``stage``, and the record of the choice."""
    n = len(final)
    solved = np.flatnonzero(final >= thr)
    fallback = False
    if not config.solved_only:
        use = np.arange(n)
    elif len(solved) >= config.min_policies:
        use = solved
    elif stage in config.fallback_unsolved:
        fallback = True
        use = np.sort(np.argsort(-final, kind="stable")[:max(config.min_policies, len(solved))])
    else:
        raise ValueError(
            f"{who}: only {len(solved)} of {n} policies reached the threshold {thr:.3f} (normalised final return), "
            f"fewer than min_policies={config.min_policies}; train longer (--set pipe_steps=...), lower min_policies, "
            f"or --set fallback_unsolved={','.join(sorted({*config.fallback_unsolved, stage}))} to use the best "
            "policies anyway (recorded as such)")
    return use, {"threshold": float(thr), "n_policies": int(n), "n_solved": int(len(solved)), "n_used": int(len(use)),
                 "fallback_used": fallback, "used": use.tolist(), "final_normalised": final.tolist()}


ROLLOUT_KEYS = ("obs", "action", "alive", "reward")  # what an LEP's trajectories need of a rollout


def rollouts(config: K.CampaignConfig, pol: dict, idx, key, keys=ROLLOUT_KEYS):
    """``rollout_episodes`` noise-free episodes of the policies ``idx`` of ``pol`` (one task): numpy
    dict of (n * episodes, ...) arrays of the rollout's ``keys`` (``envs.rollout``: also its info
    entries, e.g. "ee_pos", "tilt", "force", "terminated")."""
    lanes = [pol["lanes"][j] for j in idx]
    env = envs.make(lanes[0].task)
    params = jax.tree.map(lambda x: x[np.asarray(idx)], pol["params"])
    inst = LN.instance_params(config, lanes)
    act, episodes = pol["act"], config.rollout_episodes

    def lane(p, task_params, k):
        def policy(ps, obs, env_state, tp, t):
            return jnp.clip(act(p, obs), -1.0, 1.0), ps

        def one(kk):
            r = envs.rollout(env, policy, kk, task_params)
            return {k: r[k] for k in keys}

        return jax.vmap(one)(jax.random.split(k, episodes))

    out = jax.device_get(jax.jit(jax.vmap(lane))(params, inst, jax.random.split(key, len(lanes))))
    return jax.tree.map(lambda v: np.asarray(v).reshape((-1,) + np.asarray(v).shape[2:]), out)


def _nll_by_source(lcfg, params, held: lep.TrajectoryDataset, key, n: int) -> dict:
    """Held-out NLL (nats per action dim) of the LEP on each data source's held-out trajectories."""
    out = {}
    src = np.asarray(held.provenance.get("source_of", []))
    for name in sorted(set(src.tolist())):
        part = held.subset(np.flatnonzero(src == name))
        if part.num_windows(lcfg.h) == 0:
            continue
        s, a = lep.random_windows(key, part, lcfg.h, n)
        out[name] = float(lep.batch_nll(lcfg, params, s, a))
    return out


def lep_fit_together() -> bool:
    """Whether an LEP unit trains its LEPs (one per h) as lanes of one program (``lep.train_leps``):
    on a GPU, where the steps are latency-bound and all h take about the longest h's time; not on a
    CPU, which pays the masked steps of the shorter windows in full (paper sizes, 500 steps: 1.35x the
    wall time of one program per h; BENCHMARKS.md "The LEP fit"). The LEPs are the same up to float
    rounding either way."""
    return jax.default_backend() != "cpu"


def run_lep(config: K.CampaignConfig, unit: Unit, sources: list, units_root, out, verbose=False) -> dict:
    """The LEP step of the pipeline: select, roll out, train one LEP per h of ``config.lep_hs()`` (all
    in one program where ``lep_fit_together()``)."""
    key = jax.random.fold_in(jax.random.key(config.seed), LEP_SEED_SALT[unit.program])
    k_roll, k_split, k_train, k_nll = jax.random.split(key, 4)
    t0 = time.perf_counter()
    datasets, selection, source_of = [], {}, []
    for src in sources:
        pol = load_policies(config, units_root, src)
        for task in sorted({ln.task for ln in pol["lanes"]}):
            idx_task = [j for j, ln in enumerate(pol["lanes"]) if ln.task == task]
            use, rec = _select(pol["final_normalised"][idx_task], envs.threshold(task), config, unit.program,
                               f"{unit.name} ({task})")
            chosen = [idx_task[j] for j in use]
            r = rollouts(config, pol, chosen, jax.random.fold_in(k_roll, C.TASKS.index(task)))
            ret_n = r.pop("reward").sum(-1) / C.EPISODE_STEPS[task]
            rec["rollout_normalised_mean"] = float(ret_n.mean())
            lanes = [pol["lanes"][j] for j in chosen]
            prov = {"source": LEP_SOURCE[task], "task": task, "unit": src.name, "unit_digest": src.digest,
                    "noise_free": True, "episodes_per_policy": config.rollout_episodes,
                    "instances": [ln.instance for ln in lanes], "selection": rec}
            datasets.append(lep.from_rollouts(r, prov))
            source_of += [LEP_SOURCE[task]] * datasets[-1].count
            selection[task] = rec
    data = datasets[0] if len(datasets) == 1 else lep.concat(datasets)
    data = dataclasses.replace(data, provenance={**data.provenance, "source_of": source_of})
    train, held = data.split(k_split, config.lep_val_frac)
    held_src = np.asarray(source_of)[held.provenance["subset"]["indices"]].tolist()
    held = dataclasses.replace(held, provenance={**held.provenance, "source_of": held_src})
    t_data = time.perf_counter() - t0
    tcfg = lep.LEPTrainConfig(lr=config.lep_lr, batch_size=config.lep_batch, steps=config.lep_steps,
                              eval_every=config.lep_eval_every, val_windows=config.lep_val_windows)
    a_tr, a_ho = train.actions[train.mask].astype(np.float64), held.actions[held.mask].astype(np.float64)
    mu, sd = a_tr.mean(0), np.maximum(a_tr.std(0), np.exp(lep.LOG_STD_MIN))
    marginal = float((0.5 * np.log(2 * np.pi * sd ** 2) + 0.5 * ((a_ho - mu) / sd) ** 2).mean())
    per_h, hs, together = {}, config.lep_hs(), lep_fit_together()
    lcfgs = [lep.LEPConfig(data.obs_size, data.act_size, h=h, hidden=config.lep_hidden) for h in hs]
    fits = []
    for group in [range(len(hs))] if together else [[j] for j in range(len(hs))]:
        fits += lep.train_leps([jax.random.fold_in(k_train, hs[j]) for j in group], [lcfgs[j] for j in group],
                               train, held, tcfg, verbose=verbose)
    for h, lcfg, (params, hist) in zip(hs, lcfgs, fits):  # ``seconds``: those of the program that trained it
        summary = {"sources": data.provenance.get("sources", []),
                   "training": {**lep.summarize(hist), "train_config": tcfg.to_dict(), "n_train": train.count,
                                "n_held_out": held.count, "val_nll_marginal_gaussian": marginal},
                   "unit": unit.name}
        lep.save_lep(out / f"lep_h{h}.npz", params, lcfg, summary)
        per_h[str(h)] = {"final_val_nll": float(hist["val_nll"][-1]), "best_val_nll": float(np.nanmin(hist["val_nll"])),
                         "val_nll_init": float(hist["val_nll_init"]), "final_train_nll": float(hist["train_nll"][-1]),
                         "val_nll_by_source": _nll_by_source(lcfg, params, held, jax.random.fold_in(k_nll, h),
                                                             config.lep_val_windows),
                         "train_windows": int(train.num_windows(h)), "seconds": float(hist["seconds"][-1])}
    return {"trajectories": data.count, "n_train": train.count, "n_held_out": held.count, "selection": selection,
            "lep_fit": "together" if together else "one_by_one",  # (records without it: one_by_one)
            "val_nll_marginal_gaussian": marginal, "leps": per_h,
            "timings": {"data_s": t_data, "train_s": time.perf_counter() - t0 - t_data}}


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
            record["counts"] = run_lep(config, unit, list(sources), units_root, tmp, verbose)
        record["wall_s"] = time.perf_counter() - t0
        record["end_unix_s"] = time.time()
        record.update(meta)
    return record


__all__ = ["Cancelled", "Unit", "TrainProgram", "program_keys", "spec", "digest", "prepare_train", "run_train", "run_lep", "run", "load_policies",
           "check_memory", "agent_config", "env_for", "params_template"]
