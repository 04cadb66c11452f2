"""Fig. 1's figure, drawn from ``fig1_data.npz`` alone."""
import json
from pathlib import Path

import numpy as np

from lepjax.experiments.fig1_pointmass.experiment import load_data

FIGURE_FILE = "fig1.png"
N_TOP_POLICIES = 6  # ours: highest-weight "visiting" policies drawn (start -> goal) in panel (a).


def plot(run_dir) -> list:
    """Draw ``fig1.png`` from ``fig1_data.npz`` alone: (a) example trajectories, the query history and the
    policies it singles out; (b) heading densities at that query state; (c) circular variance and (d)
    entropy against history length (analytic, LSTM, state-only). Returns [path]."""
    from lepjax.analysis.figures import plot_circular_panels, pyplot, save_figure, subplots

    run_dir = Path(run_dir)
    d = load_data(run_dir)
    cfg = json.loads(str(d["config_json"]))
    ks = d["history_lengths"]
    fig, axes = subplots(2, 2, figsize=(12, 11.5), gridspec_kw={"hspace": 0.45})
    from matplotlib.patches import Rectangle
    ax = axes[0, 0]
    for p in d["example_paths"]:
        ax.plot(p[:, 0], p[:, 1], color="0.8", linewidth=0.8)
    w = d["w_q0_kmax"]
    big = w > 1e-3
    ax.scatter(d["policy_goals"][big, 0], d["policy_goals"][big, 1], s=400 * w[big] / w.max(), color="tab:orange",
               alpha=0.7, label=f"goals weighted by p(history | policy), k = {int(ks[-1])}")
    wv = d["w_visit_q0_kmax"]
    for i in np.argsort(-wv)[:N_TOP_POLICIES]:
        a, b = d["policy_starts"][i], d["policy_goals"][i]
        ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:green", alpha=float(0.3 + 0.7 * wv[i] / wv.max()),
                linewidth=1.2)
    ax.plot([], [], color="tab:green", label=f"top-{N_TOP_POLICIES} policies, visiting weights (start -> goal)")
    qh = d["query_hist"]
    ax.scatter(qh[:, -1, 0], qh[:, -1, 1], s=6, color="tab:blue", alpha=0.5, label="query states")
    ax.plot(qh[0, :, 0], qh[0, :, 1], "k.-", label=f"query history (k = {int(ks[-1])})")
    ax.plot(*qh[0, -1], "r*", markersize=14, label="query state s")
    ax.plot(*d["query_goals"][0], "kx", markersize=10, markeredgewidth=2, zorder=5, label="its (unseen) goal")
    ax.plot([], [], color="0.8", label="training trajectories")
    box = cfg["query_box"]
    ax.add_patch(Rectangle((-box, -box), 2 * box, 2 * box, fill=False, linestyle=":", color="tab:blue"))
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-1.05, 1.05)
    ax.set_aspect("equal")
    ax.set_title("(a) point mass: trajectories, a query state and its history")
    ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2)

    ax = axes[0, 1]
    g = d["grid"]
    # colours as in panels (c), (d): plot_circular_panels draws state-only LEP, analytic, visiting, LSTM as C0-C3
    ax.plot(g, d["density_q0_analytic"][0], "--", color="C1", label="analytic, state only (k = 0)")
    ax.plot(g, d["density_q0_analytic"][-1], color="C1", label=f"analytic, history k = {int(ks[-1])}")
    ax.plot(g, d["density_q0_visit"][-1], color="C2", label=f"analytic visiting, k = {int(ks[-1])}")
    ax.plot(g, d["density_q0_lstm"][0], "--", color="C3", label="LSTM LEP, k = 0")
    ax.plot(g, d["density_q0_lstm"][-1], color="C3", label=f"LSTM LEP, k = {int(ks[-1])}")
    ax.plot(g, d["density_q0_state_only"], ":", color="C0", label="state-only LEP (h = 1)")
    phi = np.arctan2(*(d["query_goals"][0] - d["query_hist"][0, -1])[::-1])
    ax.axvline(phi, color="k", linewidth=0.8, label="heading to its goal")
    ax.axhline(1 / (2 * np.pi), color="k", linestyle=":", linewidth=1, label="uniform")
    ax.set_xlabel("heading at the query state [rad]")
    ax.set_ylabel("density")
    ax.set_title("(b) action distribution at the query state")
    ax.legend(fontsize="x-small")

    var_so = {"analytic (k = 0)": float(d["analytic_var_mean"][0]),
              "LEP h = 1": np.full(len(ks), float(d["state_only_var_mean"]))}
    ent_so = {"analytic (k = 0)": float(d["analytic_ent_mean"][0]),
              "LEP h = 1": np.full(len(ks), float(d["state_only_ent_mean"]))}
    var_h = {"analytic": d["analytic_var_mean"], "analytic, visiting": d["visit_var_mean"],
             "LSTM LEP": d["lstm_var_mean"]}
    ent_h = {"analytic": d["analytic_ent_mean"], "analytic, visiting": d["visit_ent_mean"],
             "LSTM LEP": d["lstm_ent_mean"]}
    plot_circular_panels(axes[1], ks, var_so, var_h, ent_so, ent_h)
    for ax, stat in zip(axes[1], ("var", "ent")):
        ax.axhline(float(d[f"oracle_{stat}_mean"]), color="tab:green", linestyle=":", linewidth=1,
                   label="LEP floor (diag. Gaussian, full information)")
        ax.axhline(float(d[f"true_{stat}_mean"]), color="tab:purple", linestyle=":", linewidth=1,
                   label=r"true next-heading law WN($\phi^*, \sigma^2$)")
        ax.legend(fontsize="x-small")
    axes[1, 0].set_title(f"(c) circular variance, mean over {d['query_hist'].shape[0]} query states")
    axes[1, 1].set_title("(d) entropy")
    fig.suptitle(f"Fig. 1 point mass ({cfg['preset']}): {cfg['n_pairs']} policies, heading noise "
                 f"{cfg['action_noise_std']} rad")
    path = save_figure(fig, run_dir / FIGURE_FILE)
    pyplot().close(fig)
    return [path]


__all__ = ["plot", "FIGURE_FILE"]
