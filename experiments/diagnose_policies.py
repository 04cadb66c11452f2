"""What do a campaign's trained policies do on a task, beside the scripted full and partial solutions?

    python experiments/diagnose_policies.py experiments/results/paper --unit lep1_ddpg --task force

Rolls out, noise-free, the policies a finished train unit saved (the continuous-learning pipeline's,
``lep_units.load_policies``) on their own task instances, and every scripted mode of the task
(``lepjax.envs.scripted``: the full solution and its partial versions) on the first
``--scripted-instances`` of those instances. For each it reports the normalised return, the mean of
every reward term over the episode (each in [0, 1]; ``tasks.reward_terms``), on the table tasks the
mean normal force over the episode as a multiple of the target F*, and the physical
criteria (``success.physical_criteria``: mean tilt, position error, speed ratio, contact and force
fractions over the evaluation window) with how many rollouts meet each. A policy group whose terms
sit where a partial mode's sit explores into that partial solution and stays there.

Writes ``<results>/diagnosis/<unit>_<task>.md`` (atomically; ``--out`` names another file) and prints it.
"""
import argparse
import dataclasses
import sys
from pathlib import Path

import jax
import numpy as np

from lepjax import envs
from lepjax.envs import kuka_constants as C
from lepjax.envs import scripted, success
from lepjax.envs.tasks import TERMS, WEIGHTS, episode_length_of
from lepjax.experiments import campaign
from lepjax.experiments import lanes as LN
from lepjax.experiments import lep_units
from lepjax.io import atomic_write_text, check_writable
from lepjax.runtime import records

ROLLOUT_KEYS = ("reward", "alive", "terminated", "terms", "ee_pos", "ee_vel", "tilt", "force")
ROLLOUT_SEED = 7  # the rollouts' key (ours; the policies are noise-free, the env's reset noise is not)


def summarise(traj: dict, params, task: str) -> dict:
    """Per rollout (leading axis R): normalised return, mean reward terms, physical metrics and
    criteria. ``traj``: ``envs.rollout`` output with a leading batch axis; ``params``: (R, ...)."""
    length = np.asarray(jax.vmap(episode_length_of)(params), np.float64)
    alive = np.asarray(traj["alive"], np.float64)
    out = {"return": np.asarray(traj["reward"], np.float64).sum(1) / length}
    for name in TERMS:
        out[f"term:{name}"] = (np.asarray(traj["terms"][name]) * alive).sum(1) / alive.sum(1)
    if task in C.TABLE_TASKS:  # pressing too lightly or too hard: the normal force over the episode / F*
        fz = np.asarray(traj["force"])[..., 2]
        out["normal force / F*"] = (fz * alive).sum(1) / alive.sum(1) / np.asarray(params.force, np.float64)
    ok, _ = jax.vmap(lambda tr, p: success.physical_success(task, tr, p))(traj, params)
    crit, metrics = jax.vmap(lambda tr, p: success.physical_criteria(task, tr, p))(traj, params)
    out.update({k: np.asarray(v, np.float64) for k, v in metrics.items()})
    out["success"] = np.asarray(ok, np.float64)
    out.update({f"ok:{k}": np.asarray(v, np.float64) for k, v in crit.items() if k in metrics})
    return out


def table(rows: dict, task: str, thr: float) -> str:
    """Markdown: one line per group (its means over rollouts; criteria as the fraction that meet them)."""
    weights = dict(zip(TERMS, np.asarray(WEIGHTS)[C.TASK_IDS[task]]))
    terms = [t for t in TERMS if weights[t] > 0]
    metrics = [k for k in next(iter(rows.values())) if not k.startswith(("term:", "ok:")) and k not in ("return", "success")]
    head = (["group", "n", "normalised return", "physically solved"] + [f"{t} (w {weights[t]:g})" for t in terms]
            + [m + (" (ok)" if "ok:" + m in next(iter(rows.values())) else " (median)") for m in metrics])
    force_note = "; normal force / F*: over the episode, mean (median) over rollouts" if "normal force / F*" in metrics else ""
    lines = [f"threshold {thr:.2f} (normalised return); reward terms: episode means in [0, 1]; physical metrics: "
             f"means over the evaluation window, (ok) the fraction of rollouts meeting the criterion{force_note}", "",
             "| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for name, r in rows.items():
        ret = r["return"]
        cells = [name, str(len(ret)), f"{ret.mean():.3f} [{ret.min():.3f}, {ret.max():.3f}]", f"{r['success'].mean():.0%}"]
        cells += [f"{r['term:' + t].mean():.3f}" for t in terms]
        cells += [f"{np.nanmean(r[m]):.3f}" + (f" ({r['ok:' + m].mean():.0%})" if "ok:" + m in r
                                               else f" ({np.nanmedian(r[m]):.3f})") for m in metrics]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def diagnose(results, unit_name: str, task: str, n_policies: int = None, n_scripted: int = 10, preset: str = None) -> str:
    """The markdown report (see the module docstring)."""
    config = campaign.resolve_config(results, preset)
    by_name = {u.name: u for u in campaign.plan(config)}
    if unit_name not in by_name:
        raise ValueError(f"diagnose: --unit {unit_name}: no such unit in {results}; `lepjax campaign plan` lists them")
    units_root, _, _ = campaign.folders(results)
    unit = by_name[unit_name]
    if not records.is_done(units_root, unit_name):
        raise ValueError(f"diagnose: {unit_name} is not trained in {results} yet (`lepjax campaign status`)")
    if not records.read_record(units_root, unit_name)["counts"].get("params_lanes"):
        raise ValueError(f"diagnose: {unit_name} saved no {task} policies (units keep the pipeline's policies only: "
                         "lep1_ddpg, ppo)")
    pol = lep_units.load_policies(config, units_root, unit)
    idx = [j for j, ln in enumerate(pol["lanes"]) if ln.task == task][:n_policies]
    if not idx:
        raise ValueError(f"diagnose: {unit_name} saved no {task} policies (it has {sorted({ln.task for ln in pol['lanes']})})")
    key = jax.random.PRNGKey(ROLLOUT_SEED)
    traj = lep_units.rollouts(dataclasses.replace(config, rollout_episodes=1), pol, idx, key, keys=ROLLOUT_KEYS)
    inst = LN.instance_params(config, [pol["lanes"][j] for j in idx])
    rows = {f"{unit_name} policies ({pol['lanes'][idx[0]].method}, {task})": summarise(traj, inst, task)}
    few = jax.tree.map(lambda x: x[:n_scripted], inst)
    modes = list(scripted.modes(task))
    sc = scripted.scripted_rollouts(envs.make(task), few, modes, key)
    for m, mode in enumerate(modes):
        rows[f"scripted {mode}"] = summarise({k: jax.tree.map(lambda x: x[m], sc[k]) for k in ROLLOUT_KEYS}, few, task)
    finals = np.asarray(pol["final_normalised"])[idx]
    head = (f"# {unit_name} on {task}: {len(idx)} policies, {results} (preset {config.preset})\n\n"
            f"Their last training evaluation: normalised return {finals.mean():.3f} [{finals.min():.3f}, "
            f"{finals.max():.3f}]; below, one noise-free episode each (key {ROLLOUT_SEED}); the scripted modes on the "
            f"first {len(jax.tree.leaves(few)[0])} of their instances.\n\n")
    return head + table(rows, task, success.threshold(task))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="the campaign's results folder")
    ap.add_argument("--unit", default="lep1_ddpg", help="the train unit whose saved policies to roll out")
    ap.add_argument("--task", default="force", help="reach, force, circle or circle_force")
    ap.add_argument("--policies", type=int, default=None, help="at most this many policies (default: all)")
    ap.add_argument("--scripted-instances", type=int, default=10, help="instances the scripted modes run on")
    ap.add_argument("--preset", default=None, help="the config the folder records (needed if it holds several)")
    ap.add_argument("--out", default=None, help="the report (default <results>/diagnosis/<unit>_<task>.md)")
    args = ap.parse_args(argv)
    out = Path(args.out or Path(args.results) / "diagnosis" / f"{args.unit}_{args.task}.md")
    try:
        if args.task not in C.TASK_IDS:
            raise ValueError(f"--task {args.task}: expected one of {sorted(C.TASK_IDS)}")
        for name in ("policies", "scripted_instances"):
            if getattr(args, name) is not None and getattr(args, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} {getattr(args, name)}: must be >= 1")
        check_writable(out.parent, "--out")
        text = diagnose(args.results, args.unit, args.task, args.policies, args.scripted_instances, args.preset)
    except ValueError as e:  # UserError, a bad file: one line
        print(f"diagnose_policies: {e}", file=sys.stderr)
        return 2
    atomic_write_text(out, text)
    print(text + f"\nwritten to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
