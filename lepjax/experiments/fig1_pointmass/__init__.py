"""Paper Fig. 1 / Sec. II-A (SPEC.md section 6): in the point-mass world the mixture of many goal-reaching
policies' headings at a state is near uniform, while weighting each policy by how likely it was to
produce the recent state history focuses it.

    from lepjax.experiments import fig1_pointmass as f1
    summary = f1.run(Path("runs/fig1"), "quick")       # config.json, fig1_data.npz, fig1_table.md
    f1.plot(Path("runs/fig1"))                          # fig1.png from fig1_data.npz alone

Setup
-----
* Policies: ``n_pairs`` start/goal pairs (``PointMassEnv.sample_params``). Policy i is the optimal
  feedback law "head for goal i", phi_i(s) = angle(g_i - s), with Gaussian heading noise of std
  ``action_noise_std`` (ACTION_NOISE_STD): pi_i(theta | s) = WN(theta; phi_i(s), sigma^2), a wrapped normal.
* Query states: noisy rollouts of *held-out* pairs (not among the policies nor in the LEP data). Each
  query trajectory is s_0 .. s_K (K = max history length, s_0 its start); the query state is s = s_K.
  Only trajectories whose s_K lies in the central box |x|, |y| <= ``query_box`` and is still at least
  ``query_min_ahead`` from its goal are kept (so goals surround s and the generating policy is still
  heading straight). History length k uses s_{K-k} .. s_K (k transitions; k = 0: the state only).
* Analytic mixtures, exact over the finite policy set (paper eqs. 1-2)::

      pi_c(theta | s_{K-k:K}) = sum_i w_i WN(theta; phi_i(s_K), sigma^2),
      w_i ∝ p(s_{K-k:K} | pi_i) = prod_{j=K-k}^{K-1} WN(theta^obs_j; phi_i(s_j), sigma^2)

  with theta^obs_j = angle(s_{j+1} - s_j) the heading actually taken (at fixed speed the next state is
  a deterministic function of the heading, so the transition density is the heading density up to a
  Jacobian common to all policies). k = 0 gives equal weights: the state-only mixture. Circular
  variance is exact, 1 - e^{-sigma^2/2} |sum_i w_i e^{i phi_i}|; entropy by quadrature on a
  ``grid_points`` periodic grid. The weights' effective number 1 / sum w_i^2 ("ESS") is reported too.
  "analytic, visiting" (ours, beyond the paper's equations) additionally weights policy i by how close
  its path (the segment start_i -> goal_i) passes to the window's first state s_{K-k}, a Gaussian
  kernel of width ``visit_bw``: the mixture the trajectory data (and hence the LEP) actually sample,
  where only policies that pass near a state contribute actions there (paper Fig. 1(b)).
* Learned models (``lepjax.lep``): trajectories are noisy rollouts of every pair in ``PointMassEnv``,
  truncated at arrival (within ARRIVE_TOL of the goal: only the A -> B motion, the paper's "successful
  policies"), split 90/10 by trajectory. "LSTM": the LEP with window ``lep_h``; its distribution at
  s_K after a zero carry at s_{K-k} (it has read k + 1 states, as in its training windows, hence
  max k <= lep_h - 1). "state-only": the same LEP with h = 1, i.e. trained on single states and always
  read from a zero carry: one LSTM cell from a zero state is a one-hidden-layer feed-forward network of
  s (SPEC's "state-only MLP"), trained by the same code.

Action representation (``action_repr``) and the conversion to headings
----------------------------------------------------------------------
The env's action is (1,) in [-1, 1] with heading pi * a (``lepjax/envs/pointmass.py``). It has a cut at
a = +-1 (heading +-pi): a policy heading west emits actions near +1 and near -1, which a unimodal
Gaussian cannot fit (its mean would land near 0: east). So by default ("direction") the LEP is trained
on the 2-D unit direction u = (cos theta, sin theta) of the noisy heading theta actually taken (the env
is stepped with a = theta / pi); its diagonal Gaussian N(mu, diag s^2) over u is read as the
distribution of theta = atan2(u_y, u_x): the projected normal, whose density is exact in closed form
(``projected_normal_density``). "heading": the LEP is trained on the env action a = wrap(theta) / pi
itself and its N(mu, s^2) is read modulo 2: theta = pi a is a wrapped normal (``wrapped_normal_density``).
(The env would clip an a outside [-1, 1] to a heading of +-pi rather than wrap it; the density ignores
that atom.) Statistics of the learned models are computed from the density on the grid.

Resume rule: if ``fig1_data.npz`` exists and its stored config equals the requested one, ``run`` does
not recompute and returns the stored summary with ``resumed=True``; if it exists with a different
config, ``run`` raises ``ConfigMismatch`` unless ``force=True`` (recompute and overwrite).

Modules (its config, ``Fig1Config`` with its presets and default constants, is in
``lepjax.experiments.configs``): ``analytic`` (angles,
densities, the analytic mixtures, the LEP's floor), ``learned`` (rollouts, queries, LEP training and
the learned statistics), ``experiment`` (``run``, ``load_data``, ``table``), ``figure`` (``plot``).
"""
from lepjax.experiments.fig1_pointmass.analytic import (
    analytic_stats, analytic_weights, heading_grid, learned_heading_density, projected_normal_density,
    wrapped_normal_density,
)
from lepjax.experiments.configs import ACTION_NOISE_STD, Fig1Config
from lepjax.experiments.configs import FIG1_PRESETS as PRESETS
from lepjax.experiments.configs import fig1_config as make_config
from lepjax.experiments.fig1_pointmass.experiment import ConfigMismatch, load_data, run, table
from lepjax.experiments.fig1_pointmass.figure import plot
from lepjax.experiments.fig1_pointmass.learned import learned_gaussians, learned_stats, make_dataset, make_queries

__all__ = ["PRESETS", "ACTION_NOISE_STD", "ConfigMismatch", "Fig1Config", "make_config", "run", "plot", "table",
           "load_data", "analytic_weights", "analytic_stats", "learned_gaussians", "learned_stats",
           "learned_heading_density", "projected_normal_density", "wrapped_normal_density", "heading_grid",
           "make_queries", "make_dataset"]
