"""The ``lepjax`` command line (``lepjax --help``, ``lepjax COMMAND --help``).

    lepjax reproduce FIG|all    run a paper figure (resumes an interrupted run), write figure + table
    lepjax plot FIG|all         figure + table again from a run's saved data alone
    lepjax results              the paper's claims beside ours (RESULTS.md), from stored data
    lepjax train                train lanes (seeds x instances) of one agent; curves + final params
    lepjax fit-lep              the continuous-learning pipeline (PPO -> LEP1 -> DDPG+LEP1 -> LEP2)
    lepjax campaign             an experiment as short resumable units: plan, status, run (the GPU's way)
    lepjax bench                env steps/s vs bare MJX, training steps/s, compile s, peak memory
    lepjax demo                 scripted controllers solving every KUKA task (+ partial versions)
    lepjax render               a GIF / MP4 of a trained policy, a scripted controller or an LEP sample

Every command checks its flags and that it can write its outputs before it computes anything. Bad
input, a damaged stored file or an unwritable output ends it with one line on stderr naming the flag
or file and what to do (exit status 2); Ctrl-C says whether the same command resumes (exit 130).
"""
import argparse
import json
import sys
import time
from pathlib import Path

from lepjax.envs import ENV_NAMES  # the KUKA tasks and the point mass
from lepjax.envs.kuka_constants import TASKS  # the KUKA tasks

PRESET_HELP = ("tiny: seconds-sized smoke test (the tests); quick: a small CPU run (2 instances, 1 seed, "
               "short runs: minutes); paper: the paper's protocol (one run per instance: 6 / 6 / 18 / 50, "
               "Gaussian and OU sigma grids, LEP h grid, PPO; a GPU: `lepjax campaign plan` estimates its minutes); paper3: paper "
               "+ 3 seeds, pink noise, parameter noise, gSDE and a Lillicrap-preset row (a GPU)")
PRESETS = ("tiny", "quick", "paper", "paper3")
# What Ctrl-C means for each command's work (printed in one line).
ON_INTERRUPT = {
    "reproduce": "finished units are kept: run the same command again to resume (the cut unit is redone)",
    "fit-lep": "finished units are kept: run the same command again to resume (the cut unit is redone)",
    "campaign": "finished units are kept: run the same command again to resume (the cut unit is redone)",
    "train": "train keeps no checkpoint: run it again to start over (or use lepjax reproduce, which resumes)",
}


def positive_int(text: str) -> int:
    """argparse type: an int >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive int, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive int, got {v}")
    return v


def nonnegative_float(text: str) -> float:
    """argparse type: a finite float >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return v


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after each option's help (unless None or a flag's False: the help says what
    happens then); descriptions keep their line breaks."""

    def _get_help_string(self, action):
        if action.default in (None, False) or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line: "lepjax train: error: argument --lanes: must be a positive int, got 0"."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _noise_names():
    from lepjax.exploration import NOISE_NAMES

    return [n for n in NOISE_NAMES if n != "lep"]  # an LEP needs a trained model: lepjax reproduce / fit-lep


def _figs(name):
    from lepjax import experiments

    return list(experiments.FIGURES) if name == "all" else [name]


# --------------------------------------------------------------------------- commands

def _demo(args):
    from lepjax.experiments.demo import plot_demo, run_demo
    from lepjax.io import atomic_write_text, check_writable, run_metadata

    out_dir = check_writable(args.out)
    rows, curves = run_demo(args.tasks, args.instances, args.seed)
    atomic_write_text(out_dir / "scores.json", json.dumps({"meta": run_metadata(vars(args)), "rows": rows}, indent=1))
    plot_demo(curves, out_dir / "scripted.png")
    print(f"wrote {out_dir / 'scores.json'} and {out_dir / 'scripted.png'}")
    return 0


def _print_tables(out, figs):
    for fig in figs:
        table = Path(out) / fig / f"{fig}_table.md"
        if table.exists():
            print(table.read_text())


def _reproduce(args):
    from lepjax import experiments
    from lepjax.io import check_writable
    from lepjax.runtime.progress import Progress

    out = args.out or f"runs/{args.preset}"
    check_writable(out)
    figs = _figs(args.fig)
    if "fig1" in figs and args.set:
        print(f"[fig1] --set {' '.join(args.set)} does not apply to fig1 (point mass): its preset runs")
    kuka = [f for f in figs if f != "fig1"]
    if kuka:
        experiments.config("all" if args.fig == "all" else kuka[0], args.preset, args.set)  # bad --set: now
    t0 = time.time()
    if "fig1" in figs:
        experiments.reproduce("fig1", args.preset, out)
        print(f"[fig1] finished in {time.time() - t0:.0f} s -> {experiments.run_dir('fig1', out)}")
    if kuka:
        with Progress() as progress:
            r = experiments.reproduce("all" if args.fig == "all" else kuka[0], args.preset, out, pairs=args.set,
                                      progress=progress)
        print(f"[{args.fig}] {'finished' if r['finished'] else 'NOT finished'} in {time.time() - t0:.0f} s -> {out}")
        _print_tables(out, [f for f in r["stats"]])
    return 0


def _plot(args):
    from lepjax import experiments
    from lepjax.io import check_writable

    if not Path(args.out).is_dir():
        raise ValueError(f"--out {args.out}: no such folder (run `lepjax reproduce {args.fig} --out {args.out}` first, "
                         "or give the --out folder of that run)")
    check_writable(args.out)
    stats = experiments.plot(args.fig, args.out, partial=args.partial)
    figs = sorted(stats) if args.fig == "all" else [args.fig]
    print(f"figures and tables rewritten in {args.out}: {', '.join(figs) or 'none'}")
    left = [] if args.partial else experiments.waiting(args.fig, args.out)
    for line in left:
        print(f"  not drawn, {line}")
    if left:
        print(f"  (`lepjax campaign status {args.out} --preset P` shows the units of preset P; --partial draws what is trained)")
    return 0


def _results(args):
    from lepjax.experiments.results import default_path, write_results

    path = args.path or default_path(args.out)
    print(write_results(args.out, path, force=args.force, campaign=args.campaign))
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _train(args):
    from lepjax.experiments import train_run
    from lepjax.io import check_writable, run_metadata
    from lepjax.runtime.progress import Progress

    out = check_writable(args.out)
    a = train_run.TrainArgs(**{f: getattr(args, f) for f in train_run.TrainArgs.__dataclass_fields__})
    setup = train_run.make_setup(a)  # flags checked together here, before anything compiles
    with Progress() as progress:
        result = train_run.train(setup, out, run_metadata(vars(args)), progress)
    print("final normalised return per lane:", [round(float(x), 3) for x in result["final"]], f"-> {out}")
    return 0


def _fit_lep(args):
    from lepjax.experiments import campaign, configs
    from lepjax.io import check_writable

    check_writable(args.out)
    cfg = campaign.frozen(args.out, configs.with_overrides(configs.preset(args.preset), args.set))
    units = campaign.plan(cfg)
    want = {u.name for u in units if u.kind == "lep" and u.program == args.until}
    need = set()
    while want:  # the LEP unit and everything it is made from
        name = want.pop()
        need.add(name)
        want |= set(next(u for u in units if u.name == name).deps) - need
    out = campaign.run(args.out, cfg, only=sorted(need))
    print(campaign.status_table([r for r in campaign.status(args.out, cfg) if r["name"] in need]))
    return 0 if not out["failed"] else 1


def _bench(args):
    import jax

    from lepjax.runtime import sharding
    from lepjax.experiments import bench
    from lepjax.io import atomic_write_text, check_writable, run_metadata

    what = args.what or (["runs"] if args.runs else ["env", "train"])
    bad = sorted(set(what) - {"env", "train", "runs"})
    if bad:
        raise ValueError(f"bench: unknown part(s) {bad}; valid: env, train, runs")
    if "runs" in what and not args.runs:
        raise ValueError("bench runs: give --runs DIR (a reproduce --out folder or a run directory)")
    if args.json:
        check_writable(args.json, "--json", kind="file")
    dev = sharding.device_summary()
    print(f"{dev['platform']}: {dev['device_count']} x {dev['device_kinds'][0]}; jax {jax.__version__}", flush=True)
    doc = {"meta": run_metadata(vars(args)), "device": dev}
    if "runs" in what:
        doc["runs"] = bench.run_times(args.runs)
        print(bench.runs_table(doc["runs"]), flush=True)
    if "env" in what:
        doc["env"] = bench.env_rates(args.task, args.lanes, steps=args.steps, repeats=args.repeats)
        print(bench.env_table(doc["env"]), flush=True)
    if "train" in what:
        doc["train"] = bench.train_rates(args.task, args.agents, args.lanes, repeats=args.repeats, verbose=True,
                                         num_envs=args.num_envs, train_steps=args.train_steps,
                                         ddpg_cycles=args.ddpg_cycles, replay=args.replay,
                                         eval_episodes=args.eval_episodes, lep_h=args.lep_h)
        print(f"training on {args.task}:", flush=True)
        print(bench.train_table(doc["train"]), flush=True)
    mem = sharding.peak_memory()
    print(f"peak memory: device {bench._gib(mem['device_peak_bytes'])} GiB, host {bench._gib(mem['host_peak_rss_bytes'])} "
          "GiB (resident set)", flush=True)
    doc["peak_memory"] = mem
    if args.json:
        atomic_write_text(args.json, json.dumps(doc, indent=1, default=str))
        print(f"wrote {args.json}", flush=True)
    return 0


def _render(args):
    from lepjax import render
    from lepjax.io import check_writable

    render.check_video_path(args.out)
    check_writable(args.out, "--out", kind="file")
    path = render.render_command(args)
    print(f"wrote {path}")
    return 0


# --------------------------------------------------------------------------- parser

def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (tests check that each option has a help text)."""
    ap = _Parser(prog="lepjax", formatter_class=_Formatter,
                 description="Learning to Explore in Motion and Interaction Tasks (Bogdanovic & Righetti 2019) "
                             "in JAX + MuJoCo MJX.\n\nPresets: " + PRESET_HELP)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND", parser_class=_Parser)

    def command(name, help_text):
        return sub.add_parser(name, help=help_text, description=help_text, formatter_class=_Formatter)

    r = command("reproduce", "run a paper figure (resumable: the same command continues an interrupted run), "
                "write its figure, table and statistics")
    r.add_argument("fig", help="fig1, fig3, fig4, fig5, fig6, fig7 or all")
    r.add_argument("--preset", default="quick", choices=list(PRESETS), help=PRESET_HELP)
    r.add_argument("--out", default=None, help="output folder (default: runs/<preset>)")
    r.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                   help="override fields of the experiment's config (lepjax.experiments.configs.CampaignConfig), "
                        "e.g. --set seeds=2 gaussian=0.1,0.2 pipe_steps=51200")

    p = command("plot", "figure + table again from a run's saved data (no training)")
    p.add_argument("fig", help="fig1, fig3, fig4, fig5, fig6, fig7 or all")
    p.add_argument("--out", default="runs/quick", help="the --out folder of the lepjax reproduce run (or a "
                   "campaign's results folder, e.g. experiments/results/paper)")
    p.add_argument("--partial", action="store_true", help="also draw figures with runs still to train, with the "
                   "methods whose runs are all trained (their tables and titles say PARTIAL and name the others)")

    q = command("results", "RESULTS.md: the paper's claims beside ours, from a reproduce run's stored data")
    q.add_argument("--out", default="runs/quick", help="the --out folder of lepjax reproduce")
    q.add_argument("--path", default=None, help="the file to write (default: <out>/RESULTS.md); an existing file "
                   "is not replaced by one that holds fewer results unless --force")
    q.add_argument("--force", action="store_true", help="replace --path even if it loses results")
    q.add_argument("--campaign", default=None, help="also list the units and runs of a paper-scale campaign "
                   "under way in this results folder (e.g. experiments/results/paper), and its pilots")

    t = command("train", "train lanes (seeds x task instances) of one agent on one task; writes params.npz "
                "and curves.json")
    t.add_argument("--agent", default="ddpg", choices=["ddpg", "ppo"], help="the algorithm")
    t.add_argument("--task", default="reach", choices=list(ENV_NAMES), help="the task (a KUKA task or the point mass)")
    t.add_argument("--noise", default="gaussian", choices=_noise_names(), help="DDPG's exploration process")
    t.add_argument("--sigma", type=nonnegative_float, default=0.2,
                   help="DDPG noise scale (action units; not used by param_noise)")
    t.add_argument("--lanes", type=positive_int, default=2, help="independent runs, one task instance each")
    t.add_argument("--steps", type=positive_int, default=51_200, help="env steps per lane (a multiple of --eval-every)")
    t.add_argument("--eval-every", type=positive_int, default=51_200,
                   help="env steps between noise-free evaluations (DDPG: a multiple of 100 x --num-envs; "
                        "PPO: of 2048)")
    t.add_argument("--eval-episodes", type=positive_int, default=2, help="episodes per evaluation")
    t.add_argument("--num-envs", type=positive_int, default=1, help="DDPG: envs per lane stepped together")
    t.add_argument("--seed", type=int, default=0, help="seed of the lanes' training keys")
    t.add_argument("--instance-seed", type=int, default=0, help="seed of the task instances")
    t.add_argument("--out", default="runs/train", help="output folder")

    f = command("fit-lep", "the continuous-learning pipeline up to LEP1 or LEP2 (resumable)")
    f.add_argument("--preset", default="quick", choices=list(PRESETS), help=PRESET_HELP)
    f.add_argument("--until", default="lep2", choices=["lep1", "lep2"], help="the LEP to make (and what it needs)")
    f.add_argument("--out", default="runs/continual", help="the campaign's results folder")
    f.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="config overrides (CampaignConfig)")

    b = command("bench", "what BENCHMARKS.md quotes: env steps/s (vs bare MJX), training steps/s per "
                "algorithm, compile s, peak memory; wall times of stored runs")
    b.add_argument("what", nargs="*", default=[], metavar="PART",
                   help="parts to run, of env, train, runs (default: env train; runs alone when --runs is given)")
    b.add_argument("--task", default="force", choices=list(ENV_NAMES), help="the task (a KUKA task or the point mass)")
    b.add_argument("--lanes", type=positive_int, nargs="+", default=[1, 16], help="batch sizes / lane counts")
    b.add_argument("--steps", type=positive_int, default=100, help="env control steps per timed call")
    b.add_argument("--repeats", type=positive_int, default=2, help="timed calls after a warm-up (median)")
    b.add_argument("--agents", nargs="+", default=["ddpg", "ppo"], choices=["ddpg", "ppo", "lep"],
                   help="lep: DDPG + an LEP (window --lep-h)")
    b.add_argument("--num-envs", type=positive_int, default=1, help="envs per lane (DDPG, PPO)")
    b.add_argument("--train-steps", type=positive_int, default=50, help="DDPG gradient steps per 100-step cycle")
    b.add_argument("--ddpg-cycles", type=positive_int, default=10, help="DDPG cycles per timed chunk")
    b.add_argument("--replay", type=positive_int, default=100_000, help="DDPG replay capacity per lane")
    b.add_argument("--eval-episodes", type=positive_int, default=1, help="evaluation episodes per chunk")
    b.add_argument("--lep-h", type=positive_int, default=10, help="LEP window (steps between LSTM resets)")
    b.add_argument("--runs", default=None, help="a reproduce --out folder: wall time etc. of its stored runs")
    b.add_argument("--json", default=None, help="also write every row to this file (atomically), with metadata")

    d = command("demo", "scripted controllers on every KUKA task (full and partial modes), scores against "
                "the frozen thresholds, a figure")
    d.add_argument("--instances", type=positive_int, default=2, help="random task instances per task")
    d.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS), help="tasks to run")
    d.add_argument("--seed", type=int, default=0, help="seed of the instances and rollouts")
    d.add_argument("--out", default="runs/demo", help="output folder (scores.json, scripted.png)")

    from lepjax.render import add_render_arguments  # noqa: PLC0415  (its options live with the renderer)

    add_render_arguments(command("render", "a GIF or MP4 of one episode: a trained policy (--run), a scripted "
                                 "controller (--scripted MODE) or an LEP sample (--lep FILE), with the goal, "
                                 "circle and contact force drawn in"), positive_int)
    from lepjax.experiments import campaign_cli  # noqa: PLC0415

    campaign_cli.add_parser(sub, _Formatter, PRESET_HELP)
    return ap


def _campaign(args):
    from lepjax.experiments import campaign_cli

    return campaign_cli.main(args)


HANDLERS = {"demo": _demo, "reproduce": _reproduce, "plot": _plot, "train": _train, "fit-lep": _fit_lep,
            "bench": _bench, "results": _results, "render": _render, "campaign": _campaign}


def main(argv=None):
    args = build_parser().parse_args(argv)
    import os

    from lepjax import _config

    if not os.environ.get("LEPJAX_CACHE_DIR"):  # compiled programs are kept between invocations
        _config.enable_cache(_config.DEFAULT_CLI_CACHE)
    prog = f"lepjax {args.cmd}"
    from lepjax.io import git_commit, source_digest

    git_commit(), source_digest()  # what every record of this run names: the code as it was at the start
    try:
        return HANDLERS[args.cmd](args)
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; {ON_INTERRUPT.get(args.cmd, 'nothing was written: run it again')}",
              file=sys.stderr)
        import threading

        busy = ("lepjax-unit-", "lepjax-compile")  # units side by side, compilations ahead: they sit in XLA,
        if any(t.name.startswith(busy) and t.is_alive() for t in threading.enumerate()):  # which would
            sys.stdout.flush()  # hold the exit (Python joins compiling threads) or abort at it; every
            sys.stderr.flush()  # write is atomic, so nothing is lost by leaving now
            os._exit(130)
        return 130
    except DAMAGED_FILE_ERRORS as e:  # a read that does not go through lepjax.io.read_json / load_npz yet
        print(f"{prog}: error: {damaged_file_message(e)}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as e:  # bad input (UserError is a ValueError), unwritable / damaged files
        print(f"{prog}: error: {_one_line(e)}", file=sys.stderr)
        return 2


def _damaged_file_errors():
    import zipfile
    import zlib

    return (json.JSONDecodeError, zipfile.BadZipFile, zlib.error, EOFError)


DAMAGED_FILE_ERRORS = _damaged_file_errors()


def damaged_file_message(e: BaseException) -> str:
    """One line for a damaged stored file read without ``lepjax.io``'s checked readers: the file (the
    innermost lepjax frame's local .json / .npz path, the kind the error fits) and where it was read."""
    root = Path(__file__).resolve().parent
    suffix = ".json" if isinstance(e, json.JSONDecodeError) else ".npz"
    where, named, tb = None, None, e.__traceback__
    while tb is not None:
        code = Path(tb.tb_frame.f_code.co_filename).resolve()
        if root in code.parents:
            where = f"{code.relative_to(root.parent)}:{tb.tb_lineno}"
            paths = [v for v in tb.tb_frame.f_locals.values()
                     if isinstance(v, (str, Path)) and str(v).endswith(suffix)]
            named = paths[-1] if paths else named
        tb = tb.tb_next
    what = f"stored file {named}" if named else f"a stored {suffix} file"
    return (f"{what} is truncated or corrupt ({type(e).__name__}: {_one_line(e)}; read at {where}); delete it and "
            "rerun the same command (finished work is kept; that part is computed again)")


def _one_line(e: BaseException) -> str:
    """The message of ``e`` on one line (an OSError with its file name and errno text)."""
    if isinstance(e, OSError) and e.strerror:
        text = f"{e.filename}: {e.strerror}" if e.filename else e.strerror
        text += "; check that the path exists and is writable, and that the disk has room"
    else:
        text = str(e) or type(e).__name__
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())
