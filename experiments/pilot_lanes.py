"""Train a few lanes of a campaign's train unit on this machine (a pilot), as the campaign trains them.

    python experiments/pilot_lanes.py experiments/results/paper --unit lep1_ddpg --fig fig3 --value 25
    python experiments/pilot_lanes.py experiments/results/paper --unit noise.0 --fig fig3 --value 0.2
    python experiments/pilot_lanes.py experiments/results/paper --preset paper3 --unit param_noise.0 \
        --fig fig3 --value 0.2 --seeds 0

The lanes keep their training keys and task instances, so a pilot lane is the campaign's lane up to
float rounding (``lepjax.experiments.pilots``). The pilot is written atomically, with the campaign's
record (config, commit, device, timings), to ``<results>/pilots/units/pilot-...``; the LEP units it
reads are copied there from ``<results>/units``. Run again, it reuses a finished pilot. It prints each
lane's final normalised return and first evaluation at the task's threshold, and rewrites
``<results>/pilots/pilots.md``, the table of every pilot there. The campaign's figures count the
pilots' runs for lanes no unit has trained yet (their tables say how many).
"""
import argparse
import sys

from lepjax.experiments import campaign, pilots
from lepjax.io import atomic_write_text, check_writable


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="the campaign's results folder (its config and LEP units are read)")
    ap.add_argument("--unit", required=True, help="the plan's train unit the lanes come from, e.g. lep1_ddpg")
    ap.add_argument("--fig", required=True, help="fig3 ... fig6, or pipe")
    ap.add_argument("--method", default=None, help="gaussian, ou, lep, ... (default: any)")
    ap.add_argument("--value", type=float, default=None, help="sigma or LEP h (default: any)")
    ap.add_argument("--instances", type=int, nargs="*", default=None, help="task instances (default: all)")
    ap.add_argument("--seeds", type=int, nargs="*", default=None, help="seed indices (default: all)")
    ap.add_argument("--preset", default=None, help="the config the folder records (needed if it holds several)")
    args = ap.parse_args(argv)
    try:
        configs = campaign.recorded_configs(args.results, args.preset)
        if len(configs) != 1:
            raise ValueError(f"{args.results}: records {len(configs)} configs of preset {args.preset}; "
                             "pick one with --preset")
        config = configs[0]
        unit = pilots.pilot_unit(config, args.unit, args.fig, args.method, args.value, args.instances,
                                   args.seeds)
        check_writable(pilots.root(args.results), "results")
    except ValueError as e:  # UserError, a bad file: one line
        print(f"pilot_lanes: {e}", file=sys.stderr)
        return 2
    from lepjax.runtime.progress import Progress  # noqa: PLC0415

    print(f"[pilot] {unit.name}: {len(unit.lanes)} lanes of {args.unit}", flush=True)
    with Progress() as progress:
        rec = pilots.run(args.results, config, unit, progress)
    atomic_write_text(pilots.root(args.results).parent / "pilots.md", pilots.table(args.results, config))
    for r in pilots.summary(args.results, unit)["lanes"]:
        print(f"{r['fig']} {r['method']} {r['value']:g} instance {r['instance']}: final {r['final']:.3f} "
              f"(threshold {r['threshold']:.3f}), first at threshold: {r['first_at_threshold']}")
    print(f"-> {pilots.root(args.results) / unit.name} ({rec['wall_s']:.0f} s on {rec['device']}); "
          f"{pilots.root(args.results).parent / 'pilots.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
