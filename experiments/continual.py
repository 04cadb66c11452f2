"""The continuous-learning pipeline (paper Sec. II-C / V-C, SPEC.md section 5) from one command.

    PPO on N reach instances -> trajectories -> LEP1 -> DDPG + LEP1 on N force and N circle
    instances -> trajectories -> LEP2 (ready for task 4, circle_force)

Stages whose outputs exist (``<out>/<stage>/done.json``, same config, built from the current inputs)
are skipped; see ``lepjax.lep.pipeline`` for the resume rule. Prints a stage table (time, compile time,
lanes, solved fractions, trajectory counts, LEP validation NLL) and writes it to
``<out>/stage_table.txt`` (``<out>/pipeline.json`` holds the same as data).

    python experiments/continual.py --preset tiny --out runs/continual_tiny          # CPU, minutes
    python experiments/continual.py --preset quick --out runs/continual_quick        # CPU, ~10-20 min
    python experiments/continual.py --preset paper --out runs/continual              # one GPU
    python experiments/continual.py --preset paper --set ddpg_steps=204800 --until lep1 --out ...
    python experiments/continual.py --preset tiny --out runs/x --redo lep2           # rerun lep2 only
"""
import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("LEPJAX_CACHE_DIR", str(REPO / ".jax_cache"))
if str(REPO) not in sys.path:  # the device copy of the repo has lepjax uninstalled
    sys.path.insert(0, str(REPO))

import lepjax  # noqa: E402,F401  (sets XLA_FLAGS and float32 matmul precision before jax is used)

import jax  # noqa: E402

from lepjax.io import atomic_write_text  # noqa: E402
from lepjax.lep import pipeline  # noqa: E402


def _parse_set(items):
    """["key=value", ...] -> overrides typed like the PipelineConfig fields."""
    types = {f.name: f.type for f in dataclasses.fields(pipeline.PipelineConfig)}
    out = {}
    for item in items or ():
        if "=" not in item:
            raise SystemExit(f"--set needs key=value, got {item!r}")
        k, v = item.split("=", 1)
        if k not in types or k == "preset":
            raise SystemExit(f"--set: unknown field {k!r}; fields: {sorted(set(types) - {'preset'})}")
        t = types[k]
        if t is bool:
            if v.lower() not in ("true", "false", "1", "0"):
                raise SystemExit(f"--set {k}: expected true/false, got {v!r}")
            out[k] = v.lower() in ("true", "1")
        elif t is int:
            out[k] = int(v.replace("_", ""))
        elif t is float:
            out[k] = float(v)
        else:
            out[k] = v
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=pipeline.PRESET_NAMES, default="tiny")
    ap.add_argument("--out", default=str(REPO / "runs" / "continual"), help="output folder (one subfolder per stage)")
    ap.add_argument("--force", action="store_true", help="redo stages whose recorded config differs (and later ones)")
    ap.add_argument("--redo", nargs="*", default=(), choices=pipeline.STAGES, metavar="STAGE",
                    help=f"rerun these stages (and every later one that reads them); stages: {list(pipeline.STAGES)}")
    ap.add_argument("--until", choices=pipeline.STAGES, default=None, help="stop after this stage")
    ap.add_argument("--set", nargs="*", default=(), metavar="KEY=VALUE", help="override PipelineConfig fields")
    ap.add_argument("--fast-compile", choices=("auto", "on", "off"), default="auto",
                    help="XLA:CPU optimisation level 0 for the MJX programs (auto: on for the tiny preset on CPU)")
    ap.add_argument("--plan", action="store_true", help="only print what would run, and why")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)

    config = pipeline.preset(args.preset, **_parse_set(args.set))
    cpu = jax.default_backend() == "cpu"
    fast = args.fast_compile == "on" or (args.fast_compile == "auto" and cpu and args.preset == "tiny")
    opts = pipeline.CPU_FAST_COMPILE if fast else None
    print(f"continual: preset {args.preset}, {config.lanes} lanes per task, backend {jax.default_backend()} "
          f"({jax.devices()[0].device_kind}), out {args.out}" + (" [fast compile]" if fast else ""), flush=True)
    try:
        if args.plan:
            for stage, reason in pipeline.plan(config, args.out, force=args.force, redo=args.redo).items():
                print(f"  {stage:<18} {'skip' if reason is None else 'run: ' + reason}")
            return 0
        t0 = time.perf_counter()
        result = pipeline.run_pipeline(config, args.out, force=args.force, redo=args.redo, until=args.until,
                                       verbose=not args.quiet, compiler_options=opts)
    except (pipeline.StageConfigError, pipeline.NotEnoughSolved) as e:
        print(f"continual: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    table = pipeline.stage_table(result)
    print(table)
    atomic_write_text(Path(args.out) / "stage_table.txt", table + "\n")
    print(f"continual: {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
