"""The figures BENCHMARKS.md quotes, measured here or read back from stored runs (``lepjax bench``).

  env_rates("force", [1, 64])        env control steps/s against the bare MJX loop, compile seconds
  train_rates("reach", ["ddpg", "ppo", "lep"], [1, 8])
                                     training env-steps/s per algorithm (updates and evaluation
                                     included), compile seconds, peak memory
  run_times("runs/paper")            wall, compile and training seconds, env-steps/s and peak memory
                                     of every finished unit of the campaigns stored there

The programs are the ones ``experiments/bench/bench_env.py`` and ``experiments/bench/bench_train.py`` time (those
scripts add the plain-MuJoCo C baseline, batch and lane sweeps, compilation in several processes and
the CPU fusion-emitter check). Rates are wall-clock: ``block_until_ready`` after every timed call, the
median of ``repeats`` calls after one warm-up call.
"""
import copy
import functools
import math
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from lepjax import envs
from lepjax.runtime import sharding
from lepjax.runtime.programs import compiler_options
from lepjax._config import CACHE_EVENTS
from lepjax.agents import ddpg, ppo
from lepjax.envs import arm as A
from lepjax.envs import kuka_constants as C
from lepjax.evaluation import evaluate
from lepjax.pytree import tree_bytes

SUB = C.CONTROL_SUBSTEPS  # physics steps per control step
TARGET_LANES, TARGET_STEPS, TARGET_S = 300, 1_000_000, 15 * 60  # issue 3: 300 DDPG lanes x 1 M steps < 15 min
DEFAULT_GRID = 51_200  # the agents' default eval_every (lepjax.experiments.configs.PAPER_EVAL_EVERY)
AGENTS = ("ddpg", "ppo", "lep")  # lep: DDPG + an (untrained) LEP of window h: the LSTM's cost per step


# --------------------------------------------------------------------------- environment programs

def env_program(env, batch: int, chunk: int):
    """jit(states, params, key, n_chunks) -> (states, reward sum, contact count): ``n_chunks`` x ``chunk``
    control steps of ``vmap(env.step)`` with random actions in [-1, 1] drawn inside the program."""
    step = jax.vmap(env.step, in_axes=(None, 0, 0, 0))

    def run(states, params, key, n_chunks):
        def ctrl(carry, k):
            s, rsum, csum = carry
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            _, s, r, _, info = step(None, s, a, params)
            contact = jnp.sum(jnp.any(info["force"] != 0.0, axis=-1)) if "force" in info else jnp.int32(0)
            return (s, rsum + jnp.sum(r), csum + contact), None

        def outer(i, carry):
            keys = jax.random.split(jax.random.fold_in(key, i), chunk)
            carry, _ = jax.lax.scan(ctrl, carry, keys)
            return carry

        init = (states, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))
        return jax.lax.fori_loop(0, n_chunks, outer, init)

    return jax.jit(run)


_MODELS = {}


def baseline_models(env, gravity: str = "model"):
    """(mj_model, mjx_model) for the bare-MJX and C lines. gravity="model": the env's model (its
    gravcomp holds the arm as in the env). gravity="zero": that model with gravity switched off."""
    if gravity == "model":
        return env.mj_model, env.mjx_model
    if gravity != "zero":
        raise ValueError(f"unknown baseline gravity {gravity!r}; expected 'model' or 'zero'")
    if env.task not in _MODELS:
        m = copy.deepcopy(env.mj_model)
        m.opt.gravity[:] = 0.0
        _MODELS[env.task] = (m, mjx.put_model(m))
    return _MODELS[env.task]


def bare_program(env, batch: int, chunk: int, gravity: str = "model"):
    """jit(data, key, n_chunks) -> data: ``SUB`` x ``chunk`` ``mjx.step`` per chunk on the env's model,
    ctrl = random policy torques (no reward, no kinematics refresh: what the env layer adds is the
    difference)."""
    m = baseline_models(env, gravity)[1]
    scale = jnp.asarray(C.ACTION_TORQUE_SCALE, jnp.float32)
    step = jax.vmap(lambda d, u: mjx.step(m, d.replace(ctrl=u)))

    def run(d, key, n_chunks):
        def phys(d, k):
            u = scale * jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            return step(d, u), None

        def outer(i, d):
            keys = jax.random.split(jax.random.fold_in(key, i), chunk * SUB)
            d, _ = jax.lax.scan(phys, d, keys)
            return d

        return jax.lax.fori_loop(0, n_chunks, outer, d)

    return jax.jit(run)


def contact_qpos(env):
    """A joint configuration with the tip resting on the table, found with plain MuJoCo: gravity
    compensation (the model's own gravcomp) plus a 10 N Jacobian-transpose push down from the home
    pose for 2 s."""
    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = C.HOME_QPOS
    mujoco.mj_forward(m, d)
    site = m.site("ee").id
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for _ in range(1000):
        mujoco.mj_jacSite(m, d, jp, jr, site)
        f = np.array([0.0, 0.0, -10.0]) - 20.0 * (jp @ d.qvel)
        d.ctrl[:] = d.qfrc_bias - d.qfrc_gravcomp + jp.T @ f - 2.0 * d.qvel
        mujoco.mj_step(m, d)
    if d.ncon < 1:
        raise RuntimeError("could not find a contact configuration")
    return d.qpos.copy()


def init_states(env, batch: int, start: str = "home", seed: int = 0):
    """Batched (states, params) on the host: ``reset()`` (home + noise), or with start="contact" the
    tip resting on the table (KUKA envs only)."""
    keys = jax.random.split(jax.random.PRNGKey(seed), batch)
    q = jnp.asarray(contact_qpos(env), jnp.float32) if start == "contact" else None

    def one(key):
        params = env.sample_params(key)
        _, s = env.reset(key, params)
        if q is not None:
            d = mjx.forward(env.mjx_model, s.data.replace(qpos=q))
            s = env._measure(d, s.t, A.ee_position(env.arm, d))
        return s, params

    return jax.device_get(jax.jit(jax.vmap(one))(keys))


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, out


def _compiled(jitted, *args):
    """(compiled program, compile seconds incl. lowering, whether the persistent cache served it)."""
    hits = CACHE_EVENTS["hits"]
    t0 = time.perf_counter()
    prog = jitted.lower(*args).compile()
    return prog, time.perf_counter() - t0, CACHE_EVENTS["hits"] > hits


def env_rates(task: str, lanes, steps: int = 100, repeats: int = 3, seed: int = 0) -> list:
    """Per batch size B in ``lanes``: the env's control steps/s (random actions, ``steps`` per call,
    median of ``repeats`` timed calls after a warm-up) and, for the KUKA tasks, the bare MJX loop's at
    the same B and the ratio env / bare (issue 6's physics target: >= 0.6), with compile seconds."""
    env = envs.make(task)
    rows = []
    for B in lanes:
        B = int(B)
        states, params = jax.device_put(init_states(env, B, seed=seed))
        n = jnp.int32(1)
        row = {"task": task, "lanes": B, "ctrl_steps_per_call": steps}
        prog, row["compile_env_s"], row["env_cache_hit"] = _compiled(env_program(env, B, steps), states, params,
                                                                     jax.random.key(1), n)
        keys = [jax.random.key(10 + i) for i in range(repeats + 1)]
        times = [_timed(prog, states, params, k, n)[0] for k in keys][1:]
        row["env_ctrl_steps_per_s"] = B * steps / statistics.median(times)
        if hasattr(env, "mjx_model"):
            bare, row["compile_bare_s"], row["bare_cache_hit"] = _compiled(bare_program(env, B, steps), states.data,
                                                                           jax.random.key(2), n)
            times = [_timed(bare, states.data, k, n)[0] for k in keys][1:]
            row["bare_ctrl_steps_per_s"] = B * steps / statistics.median(times)
            row["env_over_bare"] = row["env_ctrl_steps_per_s"] / row["bare_ctrl_steps_per_s"]
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- training programs

def _broadcast(tree, n):
    return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (n,) + jnp.shape(x)), tree)


def _device_memory():
    """(bytes in use, peak bytes in use) of device 0, or (None, None) where not reported (CPU)."""
    stats = sharding.device_summary()["memory"][0] or {}
    return stats.get("bytes_in_use"), stats.get("peak_bytes_in_use")


class TrainCase:
    """One (agent, noise, lanes L, envs per lane E) measurement: ``lower()``, ``compile_one(what)`` for
    what in ("init", "chunk", "eval"), then ``run(repeats)`` -> its row.

    agent "ddpg": the ``baselines`` preset, ``ddpg_cycles`` cycles per chunk of 100 steps of E envs and
    ``train_steps`` gradient steps each, noise ``noise`` (sigma ``sigma`` for gaussian / ou); "lep":
    the same with an LEP of window ``lep_h`` (untrained: its cost is the trained one's); both with the
    DDPG ``preset`` (``ddpg.PRESETS``: "baselines" 64-64, "lillicrap" 400-300); "ppo": the
    ``baselines`` preset, ``ppo_cycles`` updates of 2048 transitions per chunk (2048 / E steps of E envs).
    A chunk ends with one ``eval_episodes`` evaluation, timed alone too and subtracted."""

    def __init__(self, agent, noise, lanes, env, *, num_envs=1, train_steps=50, sigma=0.2, ddpg_cycles=10,
                 ppo_cycles=1, replay=100_000, replay_dtype="float32", eval_episodes=1, lep_h=10, seed=0,
                 preset="baselines"):
        if agent not in AGENTS:
            raise ValueError(f"bench: unknown agent {agent!r}; valid: {list(AGENTS)}")
        self.agent, self.lanes, self.env = agent, int(lanes), env
        self.noise = None if agent == "ppo" else (f"h{lep_h}" if agent == "lep" else noise)
        if agent in ("ddpg", "lep"):
            k = ddpg_cycles
            self.chunk_steps = k * 100 * num_envs
            kw = dict(replay_capacity=replay, replay_dtype=replay_dtype, num_envs=num_envs, train_steps=train_steps,
                      total_steps=self.chunk_steps, eval_every=self.chunk_steps, eval_episodes=eval_episodes)
            if agent == "lep":
                from lepjax import lep  # noqa: PLC0415

                lcfg = lep.LEPConfig(obs_size=env.observation_size, act_size=env.action_size, h=lep_h)
                cfg = ddpg.make_config(preset, exploration=lep.make_lep_noise(lcfg), **kw)
                hp = ddpg.make_hparams(cfg, noise={"model": lep.init_model(jax.random.key(seed + 3), lcfg)})
            else:
                cfg = ddpg.make_config(preset, exploration=noise, **kw)
                hp = ddpg.make_hparams(cfg, noise={"sigma": sigma} if noise in ("gaussian", "ou") else None)
            mod = ddpg
        else:
            k = ppo_cycles
            if 2048 % num_envs:
                raise ValueError(f"bench: PPO num_envs must divide 2048 (Baselines' batch), got {num_envs}")
            self.chunk_steps = k * 2048
            cfg = ppo.make_config("baselines", n_steps=2048 // num_envs, num_envs=num_envs,
                                  total_steps=self.chunk_steps, eval_every=self.chunk_steps, eval_episodes=eval_episodes)
            hp = ppo.make_hparams(cfg)
            mod = ppo
        self.config, self.n_cycles, self.params_of = cfg, k, mod.params_of
        tr = mod.make_train(cfg, env)
        self.trainer = tr
        L = self.lanes
        self.keys = jax.random.split(jax.random.key(seed), L)
        self.eval_keys = jax.random.split(jax.random.key(seed + 1), L)
        self.env_params = jax.vmap(env.sample_params)(jax.random.split(jax.random.key(seed + 2), L))
        self.hps = _broadcast(hp, L)
        self.init_j = jax.jit(jax.vmap(tr.init))
        self.chunk_j = jax.jit(jax.vmap(functools.partial(tr.train_chunk, n_cycles=k)), donate_argnums=0)
        E, params_of = cfg.eval_episodes, self.params_of

        def eval_one(s, key):
            p = params_of(s)
            return evaluate(env, lambda o: tr.act(p, o), key, s.env_params, E)

        self.eval_j = jax.jit(jax.vmap(eval_one))
        self.name = (agent + (f":{noise}" if agent == "ddpg" else f":h{lep_h}" if agent == "lep" else "")
                     + (f":{preset}" if agent != "ppo" and preset != "baselines" else "")
                     + f" L={L}" + (f" E={num_envs}" if num_envs > 1 else ""))
        self.compiled, self.compile_s, self.cache_hit = {}, {}, {}

    def lower(self):
        shape = jax.eval_shape(self.init_j, self.keys, self.env_params, self.hps)
        self.state_bytes = tree_bytes(shape)
        self.lowered = {"init": self.init_j.lower(self.keys, self.env_params, self.hps),
                        "chunk": self.chunk_j.lower(shape), "eval": self.eval_j.lower(shape, self.eval_keys)}

    def compile_one(self, what):
        hits = CACHE_EVENTS["hits"]
        t0 = time.perf_counter()
        self.compiled[what] = self.lowered[what].compile(compiler_options=compiler_options(jax.default_backend()))
        self.compile_s[what] = time.perf_counter() - t0
        self.cache_hit[what] = CACHE_EVENTS["hits"] > hits
        return self.name, what, self.compile_s[what]

    def compile_all(self):
        """Lower and compile the three programs; returns the seconds that took."""
        t0 = time.perf_counter()
        self.lower()
        for what in ("chunk", "init", "eval"):
            self.compile_one(what)
        return time.perf_counter() - t0

    def run(self, repeats: int) -> dict:
        init, chunk, ev = self.compiled["init"], self.compiled["chunk"], self.compiled["eval"]
        s = jax.block_until_ready(init(self.keys, self.env_params, self.hps))
        mem_after_init, _ = _device_memory()
        t0 = time.perf_counter()
        s, m = chunk(s)
        jax.block_until_ready(s)
        t_first = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            s, m = chunk(s)
            jax.block_until_ready(s)
            times.append(time.perf_counter() - t0)
        etimes = [_timed(ev, s, self.eval_keys)[0] for _ in range(max(1, repeats))]
        in_use, peak = _device_memory()
        loss = m["vf_loss" if self.agent == "ppo" else "critic_loss"]
        finite = bool(np.all(np.isfinite(np.asarray(loss))))
        del s, m
        t_chunk, t_eval = statistics.median(times), statistics.median(etimes)
        # the subtraction is only meaningful when the evaluation is a small part of the chunk (timing
        # noise); otherwise the train rate falls back to the incl.-eval rate (an underestimate)
        unreliable = t_chunk - t_eval < 0.25 * t_chunk
        t_train = t_chunk if unreliable else t_chunk - t_eval
        L, n, cfg = self.lanes, self.chunk_steps, self.config
        lane_1m = TARGET_STEPS * t_train / n + (TARGET_STEPS / DEFAULT_GRID) * t_eval * (10 / cfg.eval_episodes)
        batches = math.ceil(TARGET_LANES / L)
        grad = (self.n_cycles * cfg.n_epochs * cfg.n_minibatches if self.agent == "ppo"
                else self.n_cycles * cfg.train_steps)
        return {
            "agent": self.agent, "noise": self.noise, "lanes": L, "chunk_steps_per_lane": n,
            "n_cycles": self.n_cycles, "num_envs": cfg.num_envs, "grad_steps_per_lane": grad,
            "eval_episodes": cfg.eval_episodes,
            **({} if self.agent == "ppo" else {"replay_capacity": cfg.replay_capacity, "replay_dtype": cfg.replay_dtype}),
            "t_first_chunk_s": t_first, "t_chunk_s": t_chunk, "t_chunk_all_s": times, "t_eval_s": t_eval,
            "train_steps_per_s": L * n / t_train, "train_steps_per_s_per_lane": n / t_train,
            "incl_eval_steps_per_s": L * n / t_chunk, "eval_subtraction_unreliable": bool(unreliable),
            "compile_s": dict(self.compile_s), "compile_cache_hits": dict(self.cache_hit),
            "state_bytes": self.state_bytes, "mem_after_init_bytes": mem_after_init,
            "mem_in_use_bytes": in_use, "peak_mem_bytes_so_far": peak,
            "host_peak_rss_bytes": sharding.peak_memory()["host_peak_rss_bytes"],
            "lane_1M_steps_s": lane_1m, "extrap_300x1M_s": batches * lane_1m, "extrap_batches": batches,
            "meets_15min": bool(batches * lane_1m < TARGET_S) if self.agent == "ddpg" else None,
            "losses_finite": finite,
        }

    def trace_chunk(self, trace_dir) -> float:
        """One train chunk (after a warm one) under ``jax.profiler.trace`` into ``trace_dir`` (a perfetto
        trace, ``device_trace.summary`` reads it); returns that chunk's wall seconds."""
        s = jax.block_until_ready(self.compiled["init"](self.keys, self.env_params, self.hps))
        s, _ = self.compiled["chunk"](s)
        jax.block_until_ready(s)
        with jax.profiler.trace(str(trace_dir), create_perfetto_trace=True):
            t0 = time.perf_counter()
            s, _ = self.compiled["chunk"](s)
            jax.block_until_ready(s)
            wall = time.perf_counter() - t0
        del s
        return wall


def train_rates(task: str, agents, lanes, *, noise: str = "gaussian", repeats: int = 2, verbose: bool = False,
                **case_kw) -> list:
    """One ``TrainCase`` row per (agent, L), compiled and run one after the other in this process
    (``noise``: DDPG's; ``case_kw``: the rest of ``TrainCase``'s keywords)."""
    env = envs.make(task)
    rows = []
    for agent in agents:
        for L in lanes:
            c = TrainCase(agent, noise if agent == "ddpg" else None, L, env, **case_kw)
            lc = c.compile_all()
            row = c.run(repeats)
            row["lower_compile_s"] = lc
            row["task"] = task
            rows.append(row)
            if verbose:
                print(f"  {c.name}: {row['train_steps_per_s']:,.0f} env-steps/s, compile {lc:.1f} s", flush=True)
    return rows


# --------------------------------------------------------------------------- stored runs

def run_times(out) -> list:
    """The campaign cost rows of every config a results folder records (``collect.cost_rows``: per
    finished unit its lanes, wall / compile / train seconds, env-steps/s, peak memory, device).
    ValueError if ``out`` holds no campaign or no finished unit."""
    from lepjax.experiments import campaign, collect  # noqa: PLC0415

    out = Path(out)
    if not out.is_dir():
        raise ValueError(f"bench: no results folder {str(out)!r} (give the --out of lepjax reproduce or campaign)")
    rows, seen = [], set()
    for cfg in campaign.recorded_configs(out):
        for r in collect.cost_rows(out, cfg):
            if r["unit"] not in seen:
                seen.add(r["unit"])
                rows.append(r)
    if not rows:
        raise ValueError(f"bench: no finished unit under {str(out)!r}")
    return rows


# --------------------------------------------------------------------------- tables

def _rate(x):
    return "-" if x is None else f"{x / 1e6:,.2f} M" if x >= 1e6 else f"{x / 1e3:,.1f} k" if x >= 1e3 else f"{x:,.0f}"


def _s(x):
    return "-" if x is None else f"{x:,.1f}"


def _gib(x):
    return "-" if not x else f"{x / 2**30:,.2f}"


def env_table(rows) -> str:
    lines = ["| task | B | env ctrl steps/s | bare MJX ctrl steps/s | env / bare | compile s (env, bare) |",
             "|---|---:|---:|---:|---:|---|"]
    for r in rows:
        ratio = f"{r['env_over_bare']:.2f}" if "env_over_bare" in r else "-"
        lines.append(f"| {r['task']} | {r['lanes']} | {_rate(r['env_ctrl_steps_per_s'])} | "
                     f"{_rate(r.get('bare_ctrl_steps_per_s'))} | {ratio} | {_s(r['compile_env_s'])}, "
                     f"{_s(r.get('compile_bare_s'))} |")
    return "\n".join(lines)


def train_table(rows, device: str = None) -> str:
    lines = ([f"Device: {device}", ""] if device else []) + [
        "| agent | lanes | env-steps/s (train) | per lane | incl. eval | chunk s | eval s | compile s (chunk) | "
        "state MiB | peak GiB | 1M-step lane | 300 x 1M (extrap.) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        name = {"lep": "ddpg + LEP"}.get(r["agent"], r["agent"]) + (f" ({r['noise']})" if r["noise"] else "")
        if r.get("num_envs", 1) > 1:
            name += f", {r['num_envs']} envs/lane"
            if r["agent"] != "ppo":
                name += f", {r['grad_steps_per_lane'] // r['n_cycles']} grad/cycle"
        peak = _gib(r["peak_mem_bytes_so_far"])
        hit = " (cache)" if r["compile_cache_hits"].get("chunk") else ""
        star = "*" if r.get("eval_subtraction_unreliable") else ""
        lines.append(
            f"| {name} | {r['lanes']} | {_rate(r['train_steps_per_s'])}{star} | {_rate(r['train_steps_per_s_per_lane'])} "
            f"| {_rate(r['incl_eval_steps_per_s'])} | {r['t_chunk_s']:.2f} | {r['t_eval_s']:.3f} "
            f"| {r['compile_s'].get('chunk', float('nan')):.0f}{hit} | {r['state_bytes'] / 2**20:,.1f} | {peak} "
            f"| {r['lane_1M_steps_s'] / 60:.1f} min | {r['extrap_300x1M_s'] / 60:.1f} min ({r['extrap_batches']}x) |")
    if any(r.get("eval_subtraction_unreliable") for r in rows):
        lines += ["", "\\* evaluation >= 75 % of the timed chunk: train rate = incl.-eval rate (lower bound)"]
    return "\n".join(lines)


def runs_table(rows) -> str:
    from lepjax.experiments.collect import cost_table  # noqa: PLC0415

    return cost_table(rows)


__all__ = ["env_program", "bare_program", "baseline_models", "contact_qpos", "init_states", "env_rates",
           "TrainCase", "train_rates", "run_times", "env_table", "train_table", "runs_table", "AGENTS"]
