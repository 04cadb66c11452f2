"""A few lanes of a campaign's train unit, trained on this machine: a pilot of the paper's runs on a CPU.

    python experiments/pilot_lanes.py experiments/results/paper --unit lep1_ddpg --fig fig3 \\
        --value 25 --instances 0 1 --out experiments/results/pilot_cpu
    python experiments/pilot_lanes.py experiments/results/paper --unit noise.0 --fig fig3 \\
        --method gaussian --value 0.2 --instances 0 1 --out experiments/results/pilot_cpu

The lanes keep their training keys and task instances (``lanes.lane_keys`` and
``lanes.instance_params`` depend on the lane alone), so a pilot lane trains as the campaign's lane
does, up to float rounding (tests/test_campaign.py): it says what those lanes will show before a GPU
runs them, and checks them after. The pilot is one unit, ``<out>/units/pilot-...``, written
atomically with the campaign's record (config, commit, device, timings); the LEP units it reads are
copied from the campaign's folder. Run again, it reuses a finished pilot unit. It prints, and writes to
``<out>/<pilot unit>.json``, each lane's final normalised return and the first evaluation at the
task's threshold; ``<out>/pilots.md`` tables every pilot in the folder.
"""
import argparse
import dataclasses
import hashlib
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from lepjax.errors import UserError
from lepjax.experiments import campaign
from lepjax.experiments import units as U
from lepjax.io import atomic_write_text, check_writable, run_metadata
from lepjax.runtime import records


def pilot_unit(config, unit_name: str, fig: str, method: str = None, value: float = None, instances=None):
    """The ``Unit`` holding the lanes of the plan's unit ``unit_name`` that belong to ``fig`` and match
    ``method`` / ``value`` / ``instances`` (None: any), named after them; UserError if none match."""
    by_name = {u.name: u for u in campaign.plan(config)}
    unit = by_name.get(unit_name)
    if unit is None or unit.kind != "train":
        trains = [u.name for u in by_name.values() if u.kind == "train"]
        raise UserError(f"--unit {unit_name!r}: not a train unit of the {config.preset} plan; choose one of {trains}")
    lanes = tuple(ln for ln in unit.lanes if ln.fig == fig and (method is None or ln.method == method)
                  and (value is None or np.isclose(ln.value, value)) and (instances is None or ln.instance in instances))
    if not lanes:
        have = sorted({f"{ln.fig} {ln.method} {ln.value:g}" for ln in unit.lanes})
        raise UserError(f"--fig {fig} --method {method} --value {value} --instances {instances}: no lane of unit "
                        f"{unit_name} matches; it holds {have}")
    tag = "-".join(str(x) for x in (fig, method, None if value is None else f"{value:g}") if x is not None)
    digest = hashlib.sha1(json.dumps([unit.digest, [ln.to_json() for ln in lanes]]).encode()).hexdigest()[:16]
    return dataclasses.replace(unit, name=f"pilot-{unit_name}-{tag}-{len(lanes)}lanes-{digest[:6]}", lanes=lanes,
                               digest=digest)


def copy_inputs(results, unit, units_root: Path) -> None:
    """Copy the LEP units ``unit`` reads from ``results/units`` into ``units_root`` (kept if there)."""
    for dep in unit.deps:
        if records.is_done(units_root, dep):
            continue
        if not records.is_done(Path(results) / "units", dep):
            raise UserError(f"{results}: unit {dep}, an input of these lanes, is not done; run the campaign "
                            f"to it first (`lepjax campaign status {results}`)")
        shutil.copytree(Path(results) / "units" / dep, units_root / dep)


def summary(config, unit, units_root: Path) -> dict:
    """Per lane: its fig, method, value, instance, final normalised return and the env steps of its
    first evaluation at the threshold (None: never); and the record's timings and device."""
    c = records.load_npz(units_root / unit.name / "curves.npz", f"pilot unit {unit.name}'s curves")
    rec = records.read_record(units_root, unit.name)
    steps = np.asarray(c["eval_steps"])
    rows = []
    for j, ln in enumerate(unit.lanes):
        curve, thr = np.asarray(c["curve_normalised"][j]), float(c["threshold"][j])
        hit = np.flatnonzero(curve >= thr)
        rows.append({"fig": ln.fig, "task": ln.task, "method": ln.method, "value": ln.value, "instance": ln.instance,
                     "seed": ln.seed, "threshold": thr, "final": float(curve[-1]), "best": float(curve.max()),
                     "first_at_threshold": int(steps[hit[0]]) if hit.size else None})
    return {"unit": unit.name, "of": unit.name.split("-")[1], "preset": config.preset, "lanes": rows,
            "curve": np.asarray(c["curve_normalised"]).round(4).tolist(), "eval_steps": steps.tolist(),
            **{k: rec.get(k) for k in ("wall_s", "device", "git_commit", "worker")},
            "meta": run_metadata({"preset": config.preset}, with_time=False)}


def table(out: Path) -> str:
    """``<out>/pilots.md``'s text: the lanes of every pilot summary in ``out`` (a lane in several pilots
    counted once), grouped by figure, method and value: runs, how many end at the threshold, how many
    ever reach it, the median env steps to the first evaluation there ("never" when fewer than half
    do), and the final normalised return's mean."""
    seen, groups, where = set(), {}, {}
    docs = [json.loads(p.read_text()) for p in sorted(Path(out).glob("pilot-*.json"))]
    for doc in sorted(docs, key=lambda d: -len(d["lanes"])):
        for r in doc["lanes"]:
            key = (r["fig"], r["method"], r["value"], r["instance"], r["seed"])
            if key not in seen:
                seen.add(key)
                groups.setdefault(key[:3], []).append(r)
                where.setdefault(key[:3], set()).add(f"{doc['of']} on {doc['device']}")
    lines = ["# Pilot lanes (experiments/pilot_lanes.py)", "",
             "Lanes of the campaign's units trained on their own, as the campaign trains them (the same keys and "
             "task instances). Not the paper's protocol: a few settings, not the best of a grid.", "",
             "| fig | method | value | runs | at threshold (end) | reached it | median steps to first | final mean | from |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for (fig, method, value), rows in sorted(groups.items()):
        first = sorted(r["first_at_threshold"] if r["first_at_threshold"] is not None else float("inf") for r in rows)
        med = first[(len(first) - 1) // 2]  # the lower median: "never" unless at least half reach it
        lines.append(f"| {fig} | {method} | {value:g} | {len(rows)} | {sum(r['final'] >= r['threshold'] for r in rows)} "
                     f"| {sum(r['first_at_threshold'] is not None for r in rows)} "
                     f"| {'never' if med == float('inf') else f'{med:,}'} "
                     f"| {np.mean([r['final'] for r in rows]):.3f} | {', '.join(sorted(where[(fig, method, value)]))} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="the campaign's results folder (its config and LEP units are read)")
    ap.add_argument("--unit", required=True, help="the plan's train unit the lanes come from, e.g. lep1_ddpg")
    ap.add_argument("--fig", required=True, help="fig3 ... fig6, or pipe")
    ap.add_argument("--method", default=None, help="gaussian, ou, lep, ... (default: any)")
    ap.add_argument("--value", type=float, default=None, help="sigma or LEP h (default: any)")
    ap.add_argument("--instances", type=int, nargs="*", default=None, help="task instances (default: all)")
    ap.add_argument("--preset", default=None, help="the config the folder records (needed if it holds several)")
    ap.add_argument("--out", required=True, help="the pilot's folder (units/ and one summary JSON per pilot)")
    args = ap.parse_args(argv)
    try:
        out = check_writable(args.out)
        configs = campaign.recorded_configs(args.results, args.preset)
        if len(configs) != 1:
            raise UserError(f"{args.results}: records {len(configs)} configs of preset {args.preset}; "
                            "pick one with --preset")
        config = configs[0]
        unit = pilot_unit(config, args.unit, args.fig, args.method, args.value, args.instances)
        units_root = out / "units"
        units_root.mkdir(exist_ok=True)
        copy_inputs(args.results, unit, units_root)
    except ValueError as e:  # UserError, a bad file: one line
        print(f"pilot_lanes: {e}", file=sys.stderr)
        return 2
    if not records.is_done(units_root, unit.name):
        from lepjax.runtime.progress import Progress  # noqa: PLC0415

        print(f"[pilot] {unit.name}: {len(unit.lanes)} lanes of {args.unit}", flush=True)
        with Progress() as progress:
            U.run(config, unit, units_root, progress=progress, worker="pilot")
    doc = summary(config, unit, units_root)
    atomic_write_text(out / f"{unit.name}.json", json.dumps(doc, indent=1))
    atomic_write_text(out / "pilots.md", table(out))
    for r in doc["lanes"]:
        print(f"{r['fig']} {r['method']} {r['value']:g} instance {r['instance']}: final {r['final']:.3f} "
              f"(threshold {r['threshold']:.3f}), first at threshold: {r['first_at_threshold']}")
    print(f"-> {out / (unit.name + '.json')} ({doc['wall_s']:.0f} s on {doc['device']}); {out / 'pilots.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
