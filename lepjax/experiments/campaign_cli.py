"""``lepjax campaign plan | status | run | replan RESULTS``: the command line of ``lepjax.experiments.campaign``
(argparse only at import; the campaign's modules load when the command runs)."""
from lepjax.experiments import configs as K


def add_parser(sub, formatter=None, preset_help: str = "") -> None:
    """The ``lepjax campaign`` subcommand."""
    text = ("an experiment as short resumable units that each fit one GPU command: plan, status, run "
            "(lepjax.experiments.campaign)")
    c = sub.add_parser("campaign", help=text, description=text, **({"formatter_class": formatter} if formatter else {}))
    c.add_argument("action", choices=["plan", "status", "run", "replan"], help="plan: every unit, its inputs, lanes "
                   "and estimated H100 minutes; status: done / running / ready / waiting / failed; run: the ready "
                   "units; replan: cut again, by the cost model as it is now, the pools of lanes none of whose "
                   "units has run (the folder records the new split)")
    c.add_argument("results", help="the results folder (e.g. experiments/results/paper)")
    c.add_argument("--preset", choices=list(K.PRESET_NAMES), default=None,
                   help=(preset_help or "tiny, quick, paper, paper3") + "; default: the one the folder records")
    c.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="config overrides (CampaignConfig)")
    c.add_argument("--budget-s", type=float, default=None, help="run: start no unit whose estimate exceeds what "
                   "is left of this many seconds (default: no budget)")
    c.add_argument("--only", nargs="*", default=None, metavar="UNIT", help="run: these units only, in this order (each still after its inputs)")
    c.add_argument("--max-units", type=int, default=None, help="run: at most this many units")
    c.add_argument("--keep-going", action="store_true", help="run: after a unit fails, go on with the units "
                   "that do not need it, then exit with an error naming the failed ones (default: stop at once)")
    c.add_argument("--worker", default=None, help="run: this worker's name in claims (default host:pid:random)")
    c.add_argument("--json", default=None, help="plan / status: also write the rows to this JSON file")


COST_PART_NAMES = {"compile": "compilation", "env_floor": "env steps' floor", "env_per_env": "env steps per env",
                   "lstm": "LEP's LSTM", "grad_floor": "gradient steps' floor", "grad_per_lane": "gradient steps per lane",
                   "eval": "evaluation", "ppo_update": "PPO updates", "lep": "LEP units"}
"""How ``cost_parts_line`` names ``costs.COST_PARTS``."""


def cost_parts_line(config, rows) -> str:
    """Where the plan's estimated H100 minutes go (``costs.unit_breakdown_s``), in all and for the units not
    done, largest first: the levers a faster campaign would pull."""
    from lepjax.experiments import costs  # noqa: PLC0415
    from lepjax.experiments.campaign import plan  # noqa: PLC0415

    state = {r["name"]: r["state"] for r in rows}
    total, left = dict.fromkeys(costs.COST_PARTS, 0.0), dict.fromkeys(costs.COST_PARTS, 0.0)
    for u in plan(config):
        for k, v in costs.unit_breakdown_s(config, u).items():
            total[k] += v
            left[k] += v * (state.get(u.name) != "done")
    parts = [f"{COST_PART_NAMES[k]} {total[k] / 60:.1f} / {left[k] / 60:.1f}"
             for k in sorted(total, key=lambda k: -total[k]) if total[k] > 0]
    return "estimated H100 minutes by part (in all / left): " + ", ".join(parts)


def main(args) -> int:
    from lepjax.experiments.campaign import folders, plan, replan, resolve_config, run, status, status_table  # noqa: PLC0415
    from lepjax.runtime import records  # noqa: PLC0415

    config = resolve_config(args.results, args.preset, args.set)
    if args.action == "plan":
        rows = [{"name": u.name, "kind": u.kind, "program": u.program, "lanes": len(u.lanes), "deps": list(u.deps),
                 "est_s": u.est_s, "digest": u.digest, "state": ""} for u in plan(config)]
        print(f"campaign {config.preset}: {len(rows)} units")
        print(status_table(rows))
        print(cost_parts_line(config, rows))
    elif args.action == "status":
        rows = status(args.results, config)
        print(status_table(rows))
        print(cost_parts_line(config, rows))
    elif args.action == "replan":
        changed = replan(args.results, config)
        for pool, (a, b) in changed.items():
            print(f"{pool}: {a} -> {b} units")
        print("re-cut " + (", ".join(changed) if changed else "nothing: every pool not yet run is cut as the cost model cuts it now"))
        rows = status(args.results, resolve_config(args.results, args.preset, args.set))
        print(status_table(rows))
    else:
        from lepjax.experiments import collect  # noqa: PLC0415

        from lepjax.runtime.progress import Progress  # noqa: PLC0415

        with Progress() as progress:
            out = run(args.results, config, budget_s=args.budget_s, only=args.only, max_units=args.max_units,
                      worker=args.worker, progress=progress, stop_on_error=not args.keep_going)
        figs = collect.plot(args.results, config)
        print(f"ran {out['ran'] or 'nothing'}; " + (f"left for a later budget: {out['skipped_budget']}; "
              if out["skipped_budget"] else "") + ("all units done" if out["done"] else "units left")
              + (f"; figures written: {sorted(figs)}" if figs else ""))
        rows = status(args.results, config)
        print(status_table(rows))
        if out["failed"]:  # --keep-going: the others ran
            failed_dir = folders(args.results)[2]
            raise ValueError(f"units failed: {', '.join(out['failed'])} (their errors: "
                             f"{', '.join(str(failed_dir / f'{n}.json') for n in out['failed'])}); "
                             "fix the cause and run again to retry them")
    if args.json:
        records.write_json(args.json, {"preset": config.preset, "rows": rows})
    return 0
