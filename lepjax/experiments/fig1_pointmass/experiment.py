"""Fig. 1 end to end: ``run`` computes the analytic and learned statistics into a run folder
(config.json, fig1_data.npz, fig1_table.md) under the resume rule of the package docstring;
``load_data`` / ``table`` read them back.
"""
import json
import math
import time
from pathlib import Path

import jax
import numpy as np

from lepjax import lep
from lepjax.envs.pointmass import POINTMASS_SPEED, PointMassEnv
from lepjax.experiments.fig1_pointmass import learned
from lepjax.experiments.fig1_pointmass.analytic import analytic_stats, heading_grid, oracle_stats
from lepjax.experiments.configs import fig1_config as make_config
from lepjax.experiments.fig1_pointmass.learned import ARRIVE_TOL, QUERY_OVERSAMPLE
from lepjax.errors import UserError
from lepjax.io import atomic_write_text, load_npz, run_metadata, save_npz

FORMAT = "lepjax.experiments.fig1_pointmass/1"
DATA_FILE, CONFIG_FILE, TABLE_FILE = "fig1_data.npz", "config.json", "fig1_table.md"
VAL_FRAC = 0.1  # ours: held-out fraction of trajectories for the LEP's validation NLL.
N_EXAMPLE_PATHS = 40  # ours: training trajectories stored for the figure's trajectory panel.
KEY_NAMES = ("pairs", "rollouts", "queries", "query_rollouts", "split", "lstm", "state_only")


class ConfigMismatch(ValueError):
    """``fig1_data.npz`` in the run folder was computed with another config (pass force=True)."""


def _config_json(cfg) -> str:
    return json.dumps(cfg.to_dict(), sort_keys=True)


def _keys(seed: int) -> dict:
    root = jax.random.key(seed)
    return {n: jax.random.fold_in(root, i) for i, n in enumerate(KEY_NAMES)}


def _summary(data: dict, resumed: bool) -> dict:
    """JSON-able summary from the saved arrays (means over query states)."""
    out = {"resumed": resumed, "config": json.loads(str(data["config_json"])),
           "history_lengths": [int(k) for k in data["history_lengths"]]}
    for name in ("analytic", "visit", "lstm", "state_only"):
        for stat in ("var", "ent"):
            out[f"{name}_{stat}"] = [float(v) for v in np.atleast_1d(data[f"{name}_{stat}_mean"])]
    for name in ("analytic", "visit"):
        out[f"{name}_ess"] = [float(v) for v in data[f"{name}_ess_mean"]]
    out["val_nll"] = {"lstm": float(data["lstm_val_nll"][-1]), "state_only": float(data["state_only_val_nll"][-1])}
    out["val_nll_init"] = {"lstm": float(data["lstm_val_nll_init"]),
                           "state_only": float(data["state_only_val_nll_init"])}
    for name in ("oracle", "true"):
        for stat in ("var", "ent"):
            out[f"{name}_{stat}"] = float(data[f"{name}_{stat}_mean"])
    return out


def table(summary: dict) -> str:
    """Markdown table of the summary (means over query states; var: circular variance, H: entropy [nats])."""
    c = summary["config"]
    lines = [
        f"Fig. 1 point mass ({c['preset']} preset): {c['n_pairs']} policies, {c['n_queries']} held-out query "
        f"states, heading noise {c['action_noise_std']} rad, LEP h = {c['lep_h']}, hidden {c['lep_hidden']}, "
        f"{c['lep_steps']} steps, action repr {c['action_repr']!r}. Means over query states; "
        f"var = circular variance, H = entropy [nats] (uniform: {math.log(2 * math.pi):.3f}).",
        "",
        "| k | analytic var | analytic H | ESS | visiting var | visiting H | visiting ESS | LSTM var | LSTM H "
        "| state-only var | state-only H |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    so_v, so_h = summary["state_only_var"][0], summary["state_only_ent"][0]
    for i, k in enumerate(summary["history_lengths"]):
        lines.append(
            f"| {k} | {summary['analytic_var'][i]:.3f} | {summary['analytic_ent'][i]:.3f} | "
            f"{summary['analytic_ess'][i]:.1f} | {summary['visit_var'][i]:.3f} | {summary['visit_ent'][i]:.3f} | "
            f"{summary['visit_ess'][i]:.1f} | {summary['lstm_var'][i]:.3f} | {summary['lstm_ent'][i]:.3f} | "
            f"{so_v:.3f} | {so_h:.3f} |")
    v, v0 = summary["val_nll"], summary["val_nll_init"]
    lines += ["", f"Reference at the query states: the true next-heading law WN(phi*, sigma^2) of the held-out policy "
              f"has var {summary['true_var']:.3f}, H {summary['true_ent']:.3f}; the best diagonal Gaussian over the "
              f"{c['action_repr']!r} action for it (the LEP's floor with full information) reads as var "
              f"{summary['oracle_var']:.3f}, H {summary['oracle_ent']:.3f}.",
              "", f"LEP validation NLL (nats per action dim): LSTM {v0['lstm']:.3f} -> {v['lstm']:.3f}, "
              f"state-only (h = 1) {v0['state_only']:.3f} -> {v['state_only']:.3f}."]
    return "\n".join(lines) + "\n"


def load_data(run_dir) -> dict:
    path = Path(run_dir) / DATA_FILE
    data = load_npz(path, "fig1 data", "delete {path} and rerun lepjax reproduce fig1 to recompute it")
    fmt = str(data.get("format", ""))
    if fmt != FORMAT:
        raise UserError(f"fig1: {path} is not a {FORMAT} file (format {fmt!r}); delete it and rerun "
                        "lepjax reproduce fig1")
    return data


def run(run_dir, preset: str = "quick", *, overrides: dict = None, verbose: bool = True, force: bool = False) -> dict:
    """Compute Fig. 1's numbers into ``run_dir`` (config.json, fig1_data.npz, fig1_table.md) and return the
    summary (means over query states per history length; ``resumed`` tells whether it was loaded).
    Resume rule in the package docstring."""
    run_dir = Path(run_dir)
    cfg = make_config(preset, overrides)
    cfg_json = _config_json(cfg)
    if (run_dir / DATA_FILE).exists() and not force:
        data = load_data(run_dir)
        if str(data["config_json"]) == cfg_json:
            if verbose:
                print(f"fig1: {run_dir / DATA_FILE} exists with this config: not recomputing", flush=True)
            return _summary(data, resumed=True)
        raise ConfigMismatch(f"fig1: {run_dir / DATA_FILE} was computed with another config; pass force=True to "
                             f"overwrite, or use another run folder.\n stored: {data['config_json']}\n wanted: "
                             f"{cfg_json}")
    arrays, meta = _compute(cfg, cfg_json, verbose)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / CONFIG_FILE, json.dumps(meta, indent=1, default=str) + "\n")
    save_npz(run_dir / DATA_FILE, **arrays)
    summary = _summary(load_data(run_dir), resumed=False)
    atomic_write_text(run_dir / TABLE_FILE, table(summary))
    if verbose:
        print(table(summary), flush=True)
    return summary


def _compute(cfg, cfg_json: str, verbose: bool):
    """(arrays of fig1_data.npz, metadata of config.json) of ``cfg``: the analytic mixtures, the two LEPs
    (window ``lep_h`` and state-only h = 1) and their statistics at the query states."""
    t0 = time.perf_counter()
    env = PointMassEnv()
    keys = _keys(cfg.seed)
    ks = np.asarray(cfg.history_lengths)
    grid = heading_grid(cfg.grid_points)
    sigma = cfg.action_noise_std

    pairs = jax.vmap(env.sample_params)(jax.random.split(keys["pairs"], cfg.n_pairs))
    starts, goals = np.asarray(pairs.start), np.asarray(pairs.goal)
    hist, q_goals, q_starts = learned.make_queries(env, cfg, keys)

    an = analytic_stats(starts, goals, hist, ks, sigma, cfg.visit_bw, grid)
    if verbose:
        print(f"fig1: analytic var by k {np.round(an['var'].mean(0), 3).tolist()} "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)

    data, obs, lengths = learned.make_dataset(env, cfg, keys, pairs)
    train, held = data.split(keys["split"], VAL_FRAC)
    lstm_cfg, lstm_p, lstm_h = learned.train_model(keys["lstm"], cfg, cfg.lep_h, train, held, verbose, "LSTM LEP")
    so_cfg, so_p, so_h = learned.train_model(keys["state_only"], cfg, 1, train, held, verbose, "state-only LEP")
    ls = learned.learned_stats(cfg.action_repr, lstm_cfg, lstm_p, hist, ks, grid)
    so = learned.learned_stats(cfg.action_repr, so_cfg, so_p, hist[:, -1:], np.zeros(1, np.int32), grid)
    phi_true = np.arctan2(q_goals[:, 1] - hist[:, -1, 1], q_goals[:, 0] - hist[:, -1, 0])
    orc = oracle_stats(cfg.action_repr, phi_true, sigma, grid)
    seconds = time.perf_counter() - t0

    # figure material: some training paths (NaN after arrival), query 0 and its top policies
    n_ex = min(N_EXAMPLE_PATHS, obs.shape[0])
    ex = obs[:n_ex].astype(np.float64)
    ex[np.arange(ex.shape[1])[None, :] > lengths[:n_ex, None]] = np.nan
    arrays = {
        "format": np.asarray(FORMAT), "config_json": np.asarray(cfg_json),
        "history_lengths": ks, "grid": grid,
        "query_hist": hist, "query_goals": q_goals, "query_starts": q_starts,
        "example_paths": ex, "policy_starts": starts, "policy_goals": goals,
        "w_q0_kmax": an["w"][0, -1], "w_visit_q0_kmax": an["w_visit"][0, -1],
        "density_q0_analytic": an["density"][0], "density_q0_visit": an["density_visit"][0],
        "density_q0_lstm": ls["density"][0], "density_q0_state_only": so["density"][0, 0],
        "lstm_val_nll": lstm_h["val_nll"], "lstm_train_nll": lstm_h["train_nll"], "lstm_steps": lstm_h["step"],
        "lstm_val_nll_init": np.asarray(lstm_h["val_nll_init"]),
        "state_only_val_nll": so_h["val_nll"], "state_only_train_nll": so_h["train_nll"],
        "state_only_val_nll_init": np.asarray(so_h["val_nll_init"]),
        "dataset_trajectories": np.asarray(data.count), "dataset_mean_length": np.asarray(lengths.mean()),
    }
    for name, src, tags in (("analytic", an, ("var", "ent", "ess")), ("visit", an, ("var_visit", "ent_visit",
                                                                                     "ess_visit")),
                            ("lstm", ls, ("var", "ent")), ("state_only", so, ("var", "ent")),
                            ("oracle", orc, ("var", "ent")), ("true", {"var": orc["true_var"],
                                                                     "ent": orc["true_ent"]}, ("var", "ent"))):
        for tag in tags:
            stat = tag.split("_")[0]
            v = np.asarray(src[tag], float)
            if name == "state_only":
                v = v[:, 0]  # (Q,): one state-only distribution per query
            arrays[f"{name}_{stat}"] = v  # per query (Q, nk) or (Q,)
            arrays[f"{name}_{stat}_mean"] = v.mean(0)
            arrays[f"{name}_{stat}_std"] = v.std(0)
    for k, v in arrays.items():
        v = np.asarray(v)
        if k != "example_paths" and np.issubdtype(v.dtype, np.floating) and not np.all(np.isfinite(v)):
            raise FloatingPointError(f"fig1: non-finite values in {k}")

    meta = run_metadata(cfg.to_dict())
    meta["seconds"] = seconds  # here, not in the data file, whose bytes depend on the config only
    meta["seeds"] = {"seed": cfg.seed,
                     "derived_keys": f"jax.random.fold_in(key(seed), i) for i, name in enumerate({list(KEY_NAMES)})"}
    meta["constants"] = {"ARRIVE_TOL": ARRIVE_TOL, "QUERY_OVERSAMPLE": QUERY_OVERSAMPLE, "VAL_FRAC": VAL_FRAC,
                         "POINTMASS_SPEED": POINTMASS_SPEED}
    meta["lep"] = {"lstm": {**lstm_cfg.to_dict(), "training": lep.summarize(lstm_h)},
                   "state_only": {**so_cfg.to_dict(), "training": lep.summarize(so_h)},
                   "dataset": data.provenance}
    return arrays, meta


__all__ = ["ConfigMismatch", "run", "table", "load_data", "FORMAT", "DATA_FILE", "CONFIG_FILE", "TABLE_FILE"]
