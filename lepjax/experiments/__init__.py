"""The paper's experiments: figure 1 (the point-mass toy) and figures 3-7 (the KUKA tasks) as a campaign.

  from lepjax import experiments
  experiments.reproduce("fig3", "quick", "runs/quick")   # runs (resumably), then writes the figure + table
  experiments.plot("fig3", "runs/quick")                 # figure + table again, from saved data alone

  fig1   point mass (Sec. II-A): state-only vs history-conditioned heading distributions
  fig3   task 1 reach: DDPG + LEP1 vs DDPG (Gaussian / OU grids) vs PPO, 6 instances
  fig4   task 2 force, LEP1, 6 instances          fig5   task 3 circle, LEP1, 18 instances
  fig6   task 4 circle + force, LEP2, 50 instances, + final-return distributions
  fig7   task 4 pooled over every parametrization (the runs of fig6)

Figures 3-7 are one campaign (``lepjax.experiments.campaign``) per results folder: ``reproduce``
plans the units the figures asked for need (the continuous-learning pipeline's PPO, LEP1, DDPG + LEP1
and LEP2 included), runs the ready ones (finished units are kept; a unit cut short is redone), then
draws every figure whose runs are all trained into ``<out>/<fig>/``. ``all`` is one campaign over
every figure; a single figure's units carry its name (``fig3-noise``), so both fit one folder.
"""
import datetime
import time
from pathlib import Path

FIGURES = ("fig1", "fig3", "fig4", "fig5", "fig6", "fig7")
PRESETS = ("tiny", "quick", "paper", "paper3")


def _check(fig):
    if fig not in FIGURES and fig != "all":
        raise ValueError(f"unknown figure {fig!r}; valid: {list(FIGURES)} or 'all'")


def run_dir(fig: str, out) -> Path:
    """Where ``fig``'s figure, table and statistics are written under ``out``."""
    _check(fig)
    return Path(out) / fig


def _fig1():
    from lepjax.experiments import fig1_pointmass  # noqa: PLC0415  (only when asked: its own module)

    return fig1_pointmass


def _campaign_figs(fig: str) -> tuple:
    from lepjax.experiments.configs import FIGS  # noqa: PLC0415

    return FIGS if fig == "all" else ("fig6",) if fig == "fig7" else (fig,)


def config(fig: str, preset: str, pairs=()):
    """The config that makes ``fig`` (or "all") at ``preset``, with ``--set`` pairs applied: a
    ``Fig1Config`` for fig1, else the campaign's ``CampaignConfig``."""
    from lepjax.experiments import configs  # noqa: PLC0415

    _check(fig)
    if fig == "fig1":
        return _fig1().make_config("paper" if preset == "paper3" else preset,
                                   dict(configs.parse_overrides(_fig1().Fig1Config, pairs)))
    return configs.with_overrides(configs.preset(preset, figures=_campaign_figs(fig)), pairs)


def reproduce(fig: str, preset: str = "quick", out="runs", *, pairs=(), budget_s: float = None, verbose: bool = True,
              progress=None) -> dict:
    """Run ``fig`` ("all": every KUKA figure as one campaign) at ``preset`` into ``out``, then write
    the figures whose runs are done. Returns {"finished", "out", "campaign" (the run's summary),
    "stats" ({fig: statistics})}."""
    _check(fig)
    t0, start = time.perf_counter(), datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    if fig == "fig1":
        d = run_dir("fig1", out)
        summary = _fig1().run(d, "paper" if preset == "paper3" else preset, verbose=verbose)  # fig1 has no seeds
        _fig1().plot(d)
        return {"finished": True, "out": str(out), "summary": summary}
    if fig == "all" and verbose:
        reproduce("fig1", preset, out, verbose=verbose)
    from lepjax.experiments import campaign, collect  # noqa: PLC0415

    cfg = config(fig, preset, pairs)
    # the figures' do-nothing reference lines, computed (and cached) beside the training, not after it
    import threading  # noqa: PLC0415

    from lepjax.experiments.configs import FIG_TASK  # noqa: PLC0415
    from lepjax.experiments.zero_action import zero_action_return  # noqa: PLC0415

    def references():
        for task in sorted({FIG_TASK[f] for f in cfg.figures}):
            try:
                zero_action_return(task)
            except Exception:  # noqa: BLE001  (computed again when the figure is drawn, where errors surface)
                return

    threading.Thread(target=references, name="lepjax-zero-action", daemon=True).start()
    cfg = campaign.frozen(out, cfg)  # the folder's split into units, if it records one
    result = campaign.run(out, cfg, budget_s=budget_s, verbose=verbose, progress=progress)
    stats = collect.plot(out, cfg)
    result.update(start_utc=start, wall_s=time.perf_counter() - t0)
    return {"finished": result["done"], "out": str(out), "campaign": result, "stats": stats}


def plot(fig: str, out="runs", preset: str = None, partial: bool = False) -> dict:
    """Figure + table of ``fig`` ("all": every figure with data) from the saved data under ``out``;
    {fig: statistics} of those drawn. A figure is drawn once all its runs are trained; ``partial``:
    also with some still to train (its table says so). ``waiting`` says what the others wait for."""
    _check(fig)
    if fig == "fig1":
        d = run_dir("fig1", out)
        if not (d / "fig1_data.npz").exists():
            raise ValueError(f"plot: no fig1 data in {d}; run `lepjax reproduce fig1` with this --out first")
        return {"paths": [str(p) for p in _fig1().plot(d)]}
    from lepjax.experiments import campaign, collect  # noqa: PLC0415

    out_stats = {}
    for cfg in campaign.recorded_configs(out, preset):
        figs = _drawable(cfg, fig)
        if figs:
            out_stats.update(collect.plot(out, cfg, figs, allow_partial=partial))
    if fig != "all" and fig not in out_stats:
        left = waiting(fig, out, preset)
        raise ValueError(f"plot: {out} holds no finished runs of {fig}: " + "; ".join(left) + " (--partial draws them)"
                         if left else f"plot: {out} holds no finished runs of {fig}; run `lepjax reproduce {fig} "
                         f"--out {out}` first")
    if (Path(out) / "fig1" / "fig1_data.npz").exists() and fig == "all":
        _fig1().plot(run_dir("fig1", out))
    return out_stats


def _drawable(cfg, fig: str) -> list:
    """The KUKA figures of ``cfg`` that ``fig`` ("all" or one figure) asks for (fig7: from fig6's runs)."""
    from lepjax.experiments.collect import config_figures  # noqa: PLC0415

    return [f for f in config_figures(cfg) if fig in ("all", f)]


def waiting(fig: str, out="runs", preset: str = None) -> list:
    """One line per figure of ``fig`` ("all") under ``out`` whose runs are not all trained yet: how many
    are, and which units are still to run, e.g. "fig3 (paper): 6 of 1 160 runs trained; units
    lep1_ddpg, noise.0 still to run"."""
    _check(fig)
    if fig == "fig1":
        return []
    from lepjax.experiments import campaign, collect  # noqa: PLC0415

    lines = []
    for cfg in campaign.recorded_configs(out, preset):
        figs = _drawable(cfg, fig)
        for f, (n, want, units) in (collect.missing(out, cfg, figs).items() if figs else ()):
            lines.append(f"{f} ({cfg.preset}): {n:,} of {want:,} runs trained".replace(",", " ")
                         + (f"; units {', '.join(units)} still to run" if units else ""))
    return lines


__all__ = ["FIGURES", "PRESETS", "config", "reproduce", "plot", "run_dir", "waiting"]
