"""A campaign's LEP units (``lepjax.experiments.units``): the pipeline policies that train units saved,
their noise-free rollouts, and the LEP step, which selects the policies that solved their instance,
rolls them out and trains one LEP per window h on their trajectories (outputs: ``lep_h<h>.npz``,
``lepjax.lep.save_lep``, and the record's selection, training and held-out NLL per data source)."""
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from lepjax import envs, lep, normalize
from lepjax.agents import common, ddpg, ppo
from lepjax.envs import kuka_constants as C
from lepjax.experiments import configs as K
from lepjax.experiments import lanes as LN
from lepjax.experiments.units import Unit, agent_config, env_for
from lepjax.runtime import records

LEP_SEED_SALT = {"lep1": 501, "lep2": 502}  # the LEP units' keys: fold_in(key(seed), salt)
LEP_SOURCE = {"reach": "ppo:reach", "force": "ddpg+lep1:force", "circle": "ddpg+lep1:circle"}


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
