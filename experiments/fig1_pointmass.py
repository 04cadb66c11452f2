"""Paper Fig. 1 (point mass, Sec. II-A): state-only vs history-conditioned heading distributions, analytic and
learned (``lepjax.experiments.fig1_pointmass``). Computes into --out (config.json, fig1_data.npz,
fig1_table.md; skipped if fig1_data.npz exists with the same config) and draws fig1.png from the saved data.

    python experiments/fig1_pointmass.py --preset quick --out runs/fig1            # CPU, < 1 min
    python experiments/fig1_pointmass.py --preset paper --out runs/fig1_paper      # one GPU
    python experiments/fig1_pointmass.py --preset quick --set action_repr='"heading"' seed=1 --out runs/x
    python experiments/fig1_pointmass.py --plot-only --out runs/fig1               # redraw fig1.png
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("LEPJAX_CACHE_DIR", str(REPO / ".jax_cache"))
if str(REPO) not in sys.path:  # the device copy of the repo has lepjax uninstalled
    sys.path.insert(0, str(REPO))

import lepjax  # noqa: E402  (XLA flags and matmul precision before jax is used)
from lepjax.experiments import fig1_pointmass as fig1  # noqa: E402


def _parse_set(items):
    """["key=value", ...] -> {key: value}, values read as JSON (bare words as strings)."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise SystemExit(f"--set needs key=value, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=sorted(fig1.PRESETS), default="quick")
    ap.add_argument("--out", default=str(REPO / "runs" / "fig1"), help="run folder")
    ap.add_argument("--set", nargs="*", default=(), metavar="KEY=VALUE", help="override config keys (JSON values)")
    ap.add_argument("--force", action="store_true", help="recompute even if fig1_data.npz exists (overwrites it)")
    ap.add_argument("--plot-only", action="store_true", help="only redraw fig1.png from fig1_data.npz")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    if not args.plot_only:
        try:
            summary = fig1.run(out, args.preset, overrides=_parse_set(args.set), verbose=not args.quiet,
                               force=args.force)
        except fig1.ConfigMismatch as e:
            print(f"fig1: {e}", file=sys.stderr)
            return 2
        if summary["resumed"] or args.quiet:
            print(fig1.table(summary))
    paths = fig1.plot(out)
    print(f"fig1: wrote {', '.join(str(p) for p in paths)}; {time.perf_counter() - t0:.1f} s (lepjax "
          f"{lepjax.__version__})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
