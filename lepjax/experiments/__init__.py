"""The paper's experiments, one entry per figure, each with presets ``quick`` (CPU, minutes) and
``paper`` (the paper's instance counts, >= 3 seeds, full grids); ``tiny`` for tests.

  from lepjax import experiments
  experiments.reproduce("fig3", "quick", "runs/quick")   # runs (resumably), then writes the figure + table
  experiments.plot("fig3", "runs/quick")                 # figure + table again, from saved data alone

  fig1   point mass (Sec. II-A): state-only vs history-conditioned heading distributions
  fig3   task 1 reach: DDPG + LEP1 vs DDPG (Gaussian / OU grids) vs PPO, 6 instances
  fig4   task 2 force, LEP1, 6 instances          fig5   task 3 circle, LEP1, 18 instances
  fig6   task 4 circle + force, LEP2, 50 instances, + final-return distributions
  fig7   task 4 pooled over every parametrization (the runs of fig6, in the same directory)

Run directories: ``<out>/fig1``, ``<out>/fig3`` ... ``<out>/task4`` (figs 6 and 7 share it). The
continuous-learning pipeline that produces the LEPs runs once per pipeline config under ``out``
(``pipeline_dir``: ``<out>/pipeline/<preset>-<hash of its config>``), so figs 3-6 share its PPO,
LEP1, DDPG + LEP1 and LEP2 stages instead of training them once per figure.
"""
import dataclasses
import datetime
import hashlib
import json
import time
from pathlib import Path

from lepjax.experiments import compare, report

FIGURES = ("fig1", "fig3", "fig4", "fig5", "fig6", "fig7")
PRESETS = ("tiny", "quick", "paper")


def run_dir(fig: str, out) -> Path:
    """Where ``fig``'s data lives under ``out``."""
    _check(fig)
    return Path(out) / ("task4" if fig in ("fig6", "fig7") else fig)


def _check(fig):
    if fig not in FIGURES:
        raise ValueError(f"unknown figure {fig!r}; valid: {list(FIGURES)} (or 'all')")


def pipeline_dir(out, config) -> Path:
    """Where the figures under ``out`` with ``config``'s pipeline config run it (one directory per config)."""
    pcfg = config.pipeline_config().to_dict()
    pcfg.pop("preset")
    digest = hashlib.sha1(json.dumps(pcfg, sort_keys=True, default=str).encode()).hexdigest()[:10]
    return Path(out) / "pipeline" / f"{config.pipeline_preset}-{digest}"


def _fig1():
    from lepjax.experiments import fig1_pointmass  # noqa: PLC0415  (only when asked: its own module)

    return fig1_pointmass


def config(fig: str, preset: str, **overrides):
    """The config object of ``fig`` at ``preset``."""
    _check(fig)
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; valid: {list(PRESETS)}")
    if fig == "fig1":
        return _fig1().make_config(preset, overrides)
    return compare.preset("fig6" if fig == "fig7" else fig, preset, **overrides)


def _parse_value(pair, key, default, text):
    try:
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError("expected true/false")
            return text.lower() in ("true", "1")
        if isinstance(default, tuple):
            kind = int if default and all(isinstance(v, int) for v in default) else float
            return tuple(kind(v) for v in text.split(",") if v.strip())
        return type(default)(text)
    except ValueError as e:
        raise ValueError(f"override {pair!r}: bad value for {key} ({type(default).__name__}): {e}") from None


def parse_overrides(fig: str, pairs) -> dict:
    """``["FIELD=VALUE", ...]`` (the CLI's ``--set``) as CompareConfig overrides, each value parsed as
    its field's type: int, float, bool (true/false/1/0), str, or a comma-separated tuple (empty: ()).
    ``pipeline.FIELD=VALUE`` sets a field of the continuous-learning pipeline that makes the figure's
    LEP (``PipelineConfig``; collected in ``pipeline_overrides``)."""
    from lepjax.lep import pipeline as lep_pipeline  # noqa: PLC0415

    _check(fig)
    pairs = list(pairs or ())
    if fig == "fig1" and pairs:
        raise ValueError(f"fig1 takes no overrides, got {pairs}")
    fields = {f.name: f for f in dataclasses.fields(compare.CompareConfig)
              if f.name not in ("fig", "preset", "pipeline_overrides")}
    pipe_fields = {f.name: f for f in dataclasses.fields(lep_pipeline.PipelineConfig) if f.name != "preset"}
    out, pipe = {}, {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        key, text = key.strip(), text.strip()
        if not sep:
            raise ValueError(f"override {pair!r} is not FIELD=VALUE")
        if key.startswith("pipeline."):
            name = key[len("pipeline."):]
            if name not in pipe_fields:
                raise ValueError(f"unknown pipeline field {name!r} in {pair!r}; valid: {sorted(pipe_fields)}")
            pipe[name] = _parse_value(pair, key, pipe_fields[name].default, text)
            continue
        if key not in fields:
            raise ValueError(f"unknown config field {key!r} in {pair!r}; valid: {sorted(fields)} "
                             "or pipeline.<field>")
        out[key] = _parse_value(pair, key, fields[key].default, text)
    if pipe:
        out["pipeline_overrides"] = tuple(sorted(pipe.items()))
    return out


def reproduce(fig: str, preset: str = "quick", out="runs", *, verbose: bool = True, max_chunks=None,
              merge: bool = False, **overrides) -> dict:
    """Run ``fig`` (skipping finished work, resuming cut-short groups), then write its figure and table.
    ``merge``: the DDPG action-noise groups share one program, and the DDPG + LEP groups another
    (``compare.run``; off by default).
    Returns a summary dict (``finished``, ``run_dir``, the figure's statistics)."""
    cfg = config(fig, preset, **overrides)
    d = run_dir(fig, out)
    t0, start = time.perf_counter(), datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    if fig == "fig1":
        summary = _fig1().run(d, preset, overrides=overrides or None, verbose=verbose)
        _fig1().plot(d)
        _record_call(d, fig, start, time.perf_counter() - t0, True)
        return {"finished": True, "run_dir": str(d), "summary": summary}
    status = compare.run(cfg, d, max_chunks=max_chunks, verbose=verbose, merge=merge,
                         pipeline_dir=pipeline_dir(out, cfg))
    out_stats = plot(fig, out) if status["finished"] else None
    _record_call(d, fig, start, time.perf_counter() - t0, status["finished"])
    return {"finished": status["finished"], "run_dir": str(d), "groups": status["groups"], "stats": out_stats}


def _record_call(d: Path, fig: str, start_utc: str, wall_s: float, finished: bool) -> None:
    """Append one ``reproduce`` call (its wall time, pipeline and compilation included) to
    ``d/timings.json`` (``compare`` records each program there; ``lepjax bench runs`` reads both)."""
    call = {"fig": fig, "start_utc": start_utc, "wall_s": wall_s, "finished": finished}
    compare.update_timings(d, lambda doc: doc["calls"].append(call))


def plot(fig: str, out="runs") -> dict:
    """Figure + table of ``fig`` from the saved data under ``out`` (no training)."""
    d = run_dir(fig, out)
    if fig == "fig1":
        return {"paths": [str(p) for p in _fig1().plot(d)]}
    return report.report(d, fig, compare.load_groups(d))


def script_main(fig: str, argv=None) -> int:
    """The ``experiments/<fig>_*.py`` entry: ``--preset``, ``--out``, ``--print-config``, ``--plot-only``,
    ``--set``."""
    import argparse
    import dataclasses
    import json

    ap = argparse.ArgumentParser(description=f"reproduce {fig} of Bogdanovic & Righetti 2019")
    ap.add_argument("--preset", default="quick", choices=list(PRESETS))
    ap.add_argument("--out", default=None, help="default runs/<preset>")
    ap.add_argument("--print-config", action="store_true", help="print the preset's config and exit")
    ap.add_argument("--plot-only", action="store_true", help="figure + table from the saved data only")
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="config overrides (parse_overrides)")
    args = ap.parse_args(argv)
    out = args.out or f"runs/{args.preset}"
    overrides = parse_overrides(fig, args.set)
    if args.print_config:
        cfg = config(fig, args.preset, **overrides)
        print(json.dumps(dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else cfg, indent=1))
        return 0
    if args.plot_only:
        plot(fig, out)
    else:
        reproduce(fig, args.preset, out, **overrides)
    table = run_dir(fig, out) / f"{fig}_table.md"
    if table.exists():
        print(table.read_text())
    return 0


__all__ = ["script_main", "FIGURES", "PRESETS", "config", "parse_overrides", "reproduce", "plot", "run_dir",
           "pipeline_dir", "compare",
           "report"]
