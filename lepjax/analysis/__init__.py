"""Statistics and figures of the experiments (SPEC sections 6-7): numpy only, no jax.

``curves``: the paper's mean-curve convergence time and spreads; ``survival``: per-run
time-to-threshold, Kaplan-Meier, RMST, speed-ups; ``aggregates``: rliable-style IQM, stratified
bootstrap CIs, probability of improvement, performance profiles; ``circular``: heading statistics of
Fig 1; ``figures``: matplotlib panels (matplotlib imported only when a plot is drawn).
"""
from lepjax.analysis.aggregates import (ALPHA, N_BOOTSTRAP, BootstrapCI, iqm, percentile_ci,
                                        performance_profile, performance_profile_ci,
                                        probability_of_improvement, probability_of_improvement_ci,
                                        probability_of_improvement_clusters,
                                        stratified_bootstrap_ci, stratified_resample_indices, cluster_bootstrap_ci)
from lepjax.analysis.circular import (circular_entropy, circular_variance, circular_variance_from_density,
                                      entropy_from_density, wrap_angle)
from lepjax.analysis.curves import Spread, final_returns, mean_and_spread, mean_curve_crossing
from lepjax.analysis.figures import (plot_circular_panels, plot_final_distributions, plot_learning_curves,
                                     plot_performance_profiles, plot_survival, save_figure, subplots)
from lepjax.analysis.survival import (CONSECUTIVE_EVALS, KaplanMeier, fraction_solved, kaplan_meier,
                                      km_median, restricted_mean, restricted_mean_batched, speedup, survival_at,
                                      time_to_threshold)

__all__ = [
    "ALPHA", "N_BOOTSTRAP", "CONSECUTIVE_EVALS", "BootstrapCI", "KaplanMeier", "Spread",
    "mean_curve_crossing", "mean_and_spread", "final_returns",
    "time_to_threshold", "fraction_solved", "kaplan_meier", "survival_at", "km_median", "restricted_mean",
    "restricted_mean_batched", "speedup",
    "iqm", "stratified_resample_indices", "percentile_ci", "stratified_bootstrap_ci", "cluster_bootstrap_ci",
    "probability_of_improvement", "probability_of_improvement_ci", "probability_of_improvement_clusters",
    "performance_profile", "performance_profile_ci",
    "wrap_angle", "circular_variance", "circular_entropy", "entropy_from_density",
    "circular_variance_from_density",
    "plot_learning_curves", "plot_final_distributions", "plot_performance_profiles", "plot_survival",
    "plot_circular_panels", "save_figure", "subplots",
]
