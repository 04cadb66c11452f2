"""Figure panels of the paper (Figs 1, 3-7) plus the statistics of SPEC section 7. matplotlib is imported
lazily (``import lepjax.analysis`` does not need it); with no display the Agg backend is used.

Every ``plot_*`` draws on given axes and returns what it computed (so numbers in captions/tables are
the plotted ones). Methods are dicts ``{name: data}``, drawn in insertion order with matplotlib's
colour cycle.
"""
import io
import os
from pathlib import Path

import numpy as np

from lepjax.analysis.aggregates import ALPHA, performance_profile, performance_profile_ci
from lepjax.analysis.curves import check_curves, mean_and_spread, mean_curve_crossing
from lepjax.analysis.survival import kaplan_meier

DPI = 150  # print-quality PNG at single-column width without multi-MB files
FILL_ALPHA = 0.25  # transparency of spread/CI bands: overlapping bands of 3-4 methods stay readable
HIST_BINS = 20  # final-return histograms: ~50 runs per method gives a few runs per bin
BANDS = {"iqr": "25-75 %", "std": "± std", "instance_std": "± instance std", "seed_std": "± seed std"}
# Below this many runs a quantile band is two or three curves' envelope, not a spread: the runs are
# drawn one by one instead (ours).
MIN_RUNS_FOR_BAND = 5
RUN_ALPHA = 0.35  # individual runs drawn thin and faint under the mean


def pyplot():
    """``matplotlib.pyplot``, switching to Agg first when there is no display and no MPLBACKEND."""
    import matplotlib
    if not os.environ.get("DISPLAY") and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def subplots(*args, **kwargs):
    """``plt.subplots`` with the backend rule of ``pyplot()``."""
    return pyplot().subplots(*args, **kwargs)


def plot_learning_curves(ax, steps, curves_by_method: dict, thr=None, strata=None, band: str = "iqr",
                         stay: int = 1, references: dict = None, min_runs_for_band: int = MIN_RUNS_FOR_BAND) -> dict:
    """Mean learning curve per method with a shaded band, the threshold line (its value in the legend)
    and a vertical dashed line where each mean curve crosses it (paper Figs 3-7).

    curves_by_method: {name: returns (R, G)}; strata: (R,) ids or {name: (R,)} (needed for the
    "instance_std"/"seed_std" bands); band: one of BANDS (named in the legend); a method with fewer
    than ``min_runs_for_band`` runs gets its runs drawn one by one instead of a band. references:
    {label: value} horizontal reference lines (e.g. the zero-action return). Returns {name: crossing
    step or inf}.
    """
    if band not in BANDS:
        raise ValueError(f"band must be one of {list(BANDS)}, got {band!r}")
    crossings = {}
    for name, returns in curves_by_method.items():
        s, r = check_curves(steps, returns)
        st = strata.get(name) if isinstance(strata, dict) else strata
        if band in ("instance_std", "seed_std") and st is None:
            raise ValueError(f"band={band!r} needs strata for method {name!r}")
        sp = mean_and_spread(r, st)
        if r.shape[0] < min_runs_for_band:
            (line,) = ax.plot(s, sp.mean, label=f"{name} (mean of {r.shape[0]}; thin: each run)")
            ax.plot(s, r.T, color=line.get_color(), alpha=RUN_ALPHA, linewidth=0.8)
        else:
            if band == "iqr":
                lo, hi = sp.q25, sp.q75
            else:
                w = {"std": sp.std, "instance_std": sp.instance_std, "seed_std": sp.seed_std}[band]
                lo, hi = sp.mean - w, sp.mean + w
            (line,) = ax.plot(s, sp.mean, label=f"{name} (mean, {BANDS[band]}, {r.shape[0]} runs)")
            ax.fill_between(s, lo, hi, color=line.get_color(), alpha=FILL_ALPHA, linewidth=0)
        if thr is not None:
            crossings[name] = mean_curve_crossing(s, r, thr, stay=stay)
            if np.isfinite(crossings[name]):
                ax.axvline(crossings[name], color=line.get_color(), linestyle="--", linewidth=1)
    if thr is not None:
        ax.axhline(thr, color="k", linestyle=":", linewidth=1, label=f"success threshold {thr:.2f}")
    for label, value in (references or {}).items():
        ax.axhline(value, color="0.45", linestyle="-.", linewidth=1, label=f"{label} {value:.2f}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("normalised evaluation return")
    ax.legend(fontsize="small")
    return crossings


def plot_final_distributions(ax, finals_by_method: dict, thr=None, bins: int = HIST_BINS,
                             kind: str = "hist") -> None:
    """Distributions of per-run final returns (paper Fig 6 right). finals_by_method: {name: (R,)};
    kind "hist" (shared bins, step histograms) or "violin"."""
    data = {k: np.asarray(v, dtype=float).ravel() for k, v in finals_by_method.items()}
    if kind == "hist":
        edges = np.histogram_bin_edges(np.concatenate(list(data.values())), bins=bins)
        for name, v in data.items():
            ax.hist(v, bins=edges, histtype="stepfilled", alpha=FILL_ALPHA * 2, label=f"{name} (n={v.size})")
        if thr is not None:
            ax.axvline(thr, color="k", linestyle=":", linewidth=1, label=f"success threshold {thr:.2f}")
        ax.set_xlabel("final normalised return")
        ax.set_ylabel("runs")
        ax.legend(fontsize="small")
    elif kind == "violin":
        ax.violinplot(list(data.values()), showmedians=True)
        ax.set_xticks(np.arange(1, len(data) + 1), list(data.keys()))
        if thr is not None:
            ax.axhline(thr, color="k", linestyle=":", linewidth=1)
        ax.set_ylabel("final normalised return")
    else:
        raise ValueError(f"kind must be 'hist' or 'violin', got {kind!r}")


def plot_performance_profiles(ax, scores_by_method: dict, taus, strata_by_method=None, n_boot: int = 0,
                              seed: int = 0, alpha: float = ALPHA) -> dict:
    """Fraction of runs with score > tau per method (rliable), with stratified bootstrap CI bands when
    ``n_boot > 0`` (e.g. ``aggregates.N_BOOTSTRAP``). Returns {name: profile (T,)}."""
    taus = np.asarray(taus, dtype=float)
    out = {}
    for name, x in scores_by_method.items():
        if n_boot > 0:
            st = (strata_by_method or {}).get(name)
            ci = performance_profile_ci(x, taus, st, n_boot=n_boot, alpha=alpha, seed=seed)
            out[name] = ci.estimate
            (line,) = ax.plot(taus, ci.estimate, label=name)
            ax.fill_between(taus, ci.lo, ci.hi, color=line.get_color(), alpha=FILL_ALPHA, linewidth=0)
        else:
            out[name] = performance_profile(x, taus)
            ax.plot(taus, out[name], label=name)
    ax.set_xlabel(r"normalised return $\tau$")
    ax.set_ylabel(r"fraction of runs with return $> \tau$")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize="small", title=f"{100 * (1 - alpha):.0f} % CI" if n_boot > 0 else None)
    return out


def plot_survival(ax, survival_by_method: dict, censor_marks: bool = True) -> dict:
    """Kaplan-Meier curves S(t) = fraction of runs not yet at threshold. survival_by_method:
    {name: (times (R,), observed (R,))} as from ``time_to_threshold``. Returns {name: KaplanMeier}."""
    out = {}
    for name, (times, observed) in survival_by_method.items():
        km = kaplan_meier(times, observed)
        out[name] = km
        t = np.concatenate([[0.0], km.times])
        (line,) = ax.step(t, np.concatenate([[1.0], km.survival]), where="post", label=name)
        if censor_marks and np.any(km.censored > 0):
            c = km.censored > 0
            ax.plot(km.times[c], km.survival[c], "+", color=line.get_color(), markersize=8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("fraction of runs not yet at threshold")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize="small", title="+ censored" if censor_marks else None)
    return out


def _as_series(v) -> dict:
    return dict(v) if isinstance(v, dict) else {"": v}


def plot_circular_panels(axes, history_lengths, var_state_only, var_history, ent_state_only,
                         ent_history) -> None:
    """Paper Fig 1 as two panels: circular variance and entropy (nats) of the action distribution
    against history length, state-only (scalar: dashed horizontal line, or (H,)) vs history-conditioned
    ((H,)). Each quantity may be a dict {label: values} (e.g. "analytic", "LSTM", "MLP")."""
    if len(axes) != 2:
        raise ValueError(f"need 2 axes (variance, entropy), got {len(axes)}")
    h = np.asarray(history_lengths, dtype=float)
    for ax, state_only, hist, ylabel in ((axes[0], var_state_only, var_history, "circular variance"),
                                         (axes[1], ent_state_only, ent_history, "entropy [nats]")):
        for label, v in _as_series(state_only).items():
            v = np.asarray(v, dtype=float)
            name = f"state only {label}".strip()
            if v.ndim == 0:
                ax.axhline(float(v), linestyle="--", color="gray", label=name)
            else:
                ax.plot(h, v, "--", marker="s", label=name)
        for label, v in _as_series(hist).items():
            ax.plot(h, np.asarray(v, dtype=float), marker="o", label=f"history {label}".strip())
        ax.set_xlabel("history length [steps]")
        ax.set_ylabel(ylabel)
    axes[0].set_ylim(-0.02, 1.02)
    axes[1].axhline(np.log(2 * np.pi), color="k", linestyle=":", linewidth=1, label=r"uniform, $\log 2\pi$")
    for ax in axes:
        ax.legend(fontsize="small")


def save_figure(fig, path, dpi: int = DPI) -> Path:
    """Render ``fig`` (format from the suffix, e.g. .png/.pdf) and write it atomically."""
    from lepjax.io import atomic_write_bytes

    path = Path(path)
    if not path.suffix:
        raise ValueError(f"path needs a suffix naming the format (.png, .pdf, ...), got {path}")
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix[1:], dpi=dpi, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())
    return path


__all__ = ["MIN_RUNS_FOR_BAND", "pyplot", "subplots", "plot_learning_curves", "plot_final_distributions",
           "plot_performance_profiles", "plot_survival", "plot_circular_panels", "save_figure"]
