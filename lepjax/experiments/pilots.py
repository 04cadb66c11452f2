"""Pilots: lanes of a campaign's train unit trained on their own, anywhere (a CPU), as the campaign
trains them, and counted in its figures.

  unit = pilots.pilot_unit(cfg, "noise.0", "fig3", method="gaussian", value=0.2)   # a Unit of those lanes
  pilots.run(results, cfg, unit)                  # -> <results>/pilots/units/<unit.name>/ (atomic)
  pilots.finished(results, cfg)                   # [(Unit, curves)] of this config's finished pilots

A lane's training key and task instance depend on the lane alone (``lanes.lane_keys``,
``lanes.instance_params``), so over a short run a pilot lane is the campaign's lane up to float
rounding (tests/test_campaign.py). Over a million steps that rounding grows, through the replay and
the updates, into another run of the same instance and seed, not a copy (docs/campaign.md). A
pilot's digest is that of its unit's and its lanes: pilots made with another config are not
counted. ``collect`` draws a figure from the campaign's units and, for the lanes none of them has
trained yet, from the pilots; its table says how many runs came from pilots.
``experiments/pilot_lanes.py`` is the command.
"""
import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from lepjax.errors import UserError
from lepjax.experiments import configs as K
from lepjax.experiments import lanes as LN
from lepjax.runtime import records

PILOTS = "pilots"  # <results>/pilots/units/: the pilots of the campaign in <results>
PREFIX = "pilot-"


def root(results) -> Path:
    """Where the pilots of the campaign in ``results`` are written: ``<results>/pilots/units``."""
    return Path(results) / PILOTS / "units"


def digest(unit, lanes) -> str:
    """A pilot's digest: of its unit's (config and inputs) and its lanes."""
    return hashlib.sha1(json.dumps([unit.digest, [ln.to_json() for ln in lanes]]).encode()).hexdigest()[:16]


def pilot_unit(config: K.CampaignConfig, unit_name: str, fig: str, method: str = None, value: float = None,
               instances=None, seeds=None):
    """The ``Unit`` holding the lanes of the plan's unit ``unit_name`` that belong to ``fig`` and match
    ``method`` / ``value`` / ``instances`` / ``seeds`` (None: any), named after them; UserError if none match."""
    from lepjax.experiments import campaign  # noqa: PLC0415

    by_name = {u.name: u for u in campaign.plan(config)}
    unit = by_name.get(unit_name)
    if unit is None or unit.kind != "train":
        trains = [u.name for u in by_name.values() if u.kind == "train"]
        raise UserError(f"--unit {unit_name!r}: not a train unit of the {config.preset} plan; choose one of {trains}")
    lanes = tuple(ln for ln in unit.lanes if ln.fig == fig and (method is None or ln.method == method)
                  and (value is None or np.isclose(ln.value, value)) and (instances is None or ln.instance in instances)
                  and (seeds is None or ln.seed in seeds))
    if not lanes:
        have = sorted({f"{ln.fig} {ln.method} {ln.value:g}" for ln in unit.lanes})
        raise UserError(f"--fig {fig} --method {method} --value {value} --instances {instances} --seeds {seeds}: "
                        f"no lane of unit {unit_name} matches; it holds {have} (seeds "
                        f"{sorted({ln.seed for ln in unit.lanes})})")
    tag = "-".join(str(x) for x in (fig, method, None if value is None else f"{value:g}") if x is not None)
    d = digest(unit, lanes)
    return dataclasses.replace(unit, name=f"{PREFIX}{unit_name}-{tag}-{len(lanes)}lanes-{d[:6]}", lanes=lanes, digest=d)


def copy_inputs(results, unit) -> None:
    """Copy the LEP units ``unit`` reads from ``<results>/units`` beside the pilots (kept if there;
    git ignores the copies)."""
    dest = root(results)
    for dep in unit.deps:
        if records.is_done(dest, dep):
            continue
        if not records.is_done(Path(results) / "units", dep):
            raise UserError(f"{results}: unit {dep}, an input of these lanes, is not done; run the campaign "
                            f"to it first (`lepjax campaign status {results}`)")
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copytree(Path(results) / "units" / dep, dest / dep)


def run(results, config: K.CampaignConfig, unit, progress=None) -> dict:
    """Train the pilot ``unit`` into ``<results>/pilots/units/`` (atomically, with the campaign's
    record) unless it is there; returns its record."""
    from lepjax.experiments import units as U  # noqa: PLC0415

    if not records.is_done(root(results), unit.name):
        copy_inputs(results, unit)
        U.run(config, unit, root(results), progress=progress, worker="pilot")
    return records.read_record(root(results), unit.name)


def finished(results, config: K.CampaignConfig) -> list:
    """[(Unit, curves)] of the finished pilots in ``results`` made with ``config`` (their digests match
    the plan's), largest first."""
    from lepjax.experiments import campaign  # noqa: PLC0415

    base = root(results)
    if not base.is_dir():
        return []
    unit_of = {ln: u for u in campaign.plan(config) if u.kind == "train" for ln in u.lanes}
    out = []
    for d in sorted(base.glob(f"{PREFIX}*")):
        if not records.is_done(base, d.name):
            continue
        rec = records.read_record(base, d.name)
        lanes = tuple(LN.from_json(rec["lanes"]))
        owners = {unit_of.get(ln) for ln in lanes}
        if len(owners) != 1 or None in owners or digest(owners.pop(), lanes) != rec["digest"]:
            continue  # another config's pilot
        unit = dataclasses.replace(unit_of[lanes[0]], name=d.name, lanes=lanes, digest=rec["digest"])
        curves = records.load_npz(d / "curves.npz", f"pilot {d.name}'s curves")
        out.append((unit, curves))
    return sorted(out, key=lambda uc: -len(uc[0].lanes))


def summary(results, unit) -> dict:
    """Per lane of the finished pilot ``unit``: fig, method, value, instance, seed, threshold, final
    and best normalised return, and the env steps of its first evaluation at the threshold (None:
    never); its curves, and the record's wall time, device and commit."""
    c = records.load_npz(root(results) / unit.name / "curves.npz", f"pilot {unit.name}'s curves")
    rec = records.read_record(root(results), unit.name)
    steps = np.asarray(c["eval_steps"])
    rows = []
    for j, ln in enumerate(unit.lanes):
        curve, thr = np.asarray(c["curve_normalised"][j]), float(c["threshold"][j])
        hit = np.flatnonzero(curve >= thr)
        rows.append({"fig": ln.fig, "task": ln.task, "method": ln.method, "value": ln.value, "instance": ln.instance,
                     "seed": ln.seed, "threshold": thr, "final": float(curve[-1]), "best": float(curve.max()),
                     "first_at_threshold": int(steps[hit[0]]) if hit.size else None})
    return {"unit": unit.name, "lanes": rows, "curve": np.asarray(c["curve_normalised"]).round(4).tolist(),
            "eval_steps": steps.tolist(), **{k: rec.get(k) for k in ("wall_s", "device", "git_commit", "worker")}}


def table(results, config: K.CampaignConfig) -> str:
    """``<results>/pilots/pilots.md``'s text: the lanes of the finished pilots of ``config`` (a lane in
    several pilots counted once), by figure, method and value: runs, how many end at the threshold,
    how many ever reach it, the median env steps to the first evaluation there ("never" when fewer
    than half do), the final normalised return's mean, and the devices."""
    seen, groups = set(), {}
    for unit, _ in finished(results, config):
        s = summary(results, unit)
        for r in s["lanes"]:
            key = (r["fig"], r["method"], r["value"], r["instance"], r["seed"])
            if key not in seen:
                seen.add(key)
                groups.setdefault(key[:3], []).append(dict(r, device=s["device"]))
    lines = [f"# Pilots of the {config.preset} campaign (experiments/pilot_lanes.py)", "",
             "Lanes of the campaign's units trained on their own, as the campaign trains them (the same keys and "
             "task instances); the figures count them where no unit has trained those lanes yet.", "",
             "| fig | method | value | runs | at threshold (end) | reached it | median steps to first | final mean | device |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for (fig, method, value), rows in sorted(groups.items()):
        first = sorted(r["first_at_threshold"] if r["first_at_threshold"] is not None else float("inf") for r in rows)
        med = first[(len(first) - 1) // 2]  # the lower median: "never" unless at least half reach it
        lines.append(f"| {fig} | {method} | {value:g} | {len(rows)} | {sum(r['final'] >= r['threshold'] for r in rows)} "
                     f"| {sum(r['first_at_threshold'] is not None for r in rows)} "
                     f"| {'never' if med == float('inf') else f'{med:,}'} "
                     f"| {np.mean([r['final'] for r in rows]):.3f} | {', '.join(sorted({r['device'] for r in rows}))} |")
    return "\n".join(lines) + "\n"


__all__ = ["PILOTS", "root", "digest", "pilot_unit", "copy_inputs", "run", "finished", "summary", "table"]
