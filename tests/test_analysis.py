"""lepjax.analysis against scipy (where scipy has the statistic) and hand-worked cases."""
import inspect

import numpy as np
import pytest
import scipy.stats as st

from lepjax import analysis as A

# ----------------------------------------------------------------------------- curves
STEPS = np.array([0.0, 10, 20, 30, 40, 50])


def test_mean_curve_crossing_first_and_stay():
    r = np.array([[0, .2, .6, .4, .8, .9, .9],
                  [0, .4, .6, .5, .8, .9, .9]])  # mean: 0 .3 .6 .45 .8 .9 .9
    s = np.arange(7) * 100.0
    assert A.mean_curve_crossing(s, r, 0.5) == 200.0
    assert A.mean_curve_crossing(s, r, 0.5, stay=2) == 400.0
    assert A.mean_curve_crossing(s, r, 0.5, stay=3) == 400.0
    assert A.mean_curve_crossing(s, r, 0.5, stay=4) == np.inf  # window no longer fits after the dip
    assert A.mean_curve_crossing(s, r, 0.95) == np.inf
    assert A.mean_curve_crossing(s, r, 0.6) == 200.0  # >= counts


def test_mean_and_spread_with_strata():
    rng = np.random.default_rng(0)
    r = rng.normal(size=(6, 4))
    strata = np.array([0, 0, 0, 1, 1, 2])
    sp = A.mean_and_spread(r, strata)
    np.testing.assert_allclose(sp.mean, r.mean(0))
    np.testing.assert_allclose(sp.std, r.std(0, ddof=1))
    np.testing.assert_allclose(sp.q25, np.percentile(r, 25, axis=0))
    np.testing.assert_allclose(sp.q75, np.percentile(r, 75, axis=0))
    means = np.stack([r[:3].mean(0), r[3:5].mean(0), r[5]])
    np.testing.assert_allclose(sp.instance_std, means.std(0, ddof=1))
    # instance 2 has one seed: it carries no seed spread
    np.testing.assert_allclose(sp.seed_std, (r[:3].std(0, ddof=1) + r[3:5].std(0, ddof=1)) / 2)
    assert A.mean_and_spread(r).instance_std is None


def test_final_returns():
    r = np.array([[0, 1, 2, 3.0], [4, 5, 6, 8.0]])
    np.testing.assert_allclose(A.final_returns(r), [3, 8])
    np.testing.assert_allclose(A.final_returns(r, last=2), [2.5, 7])


# ----------------------------------------------------------------------------- time to threshold
def test_time_to_threshold_hand_cases():
    r = np.array([
        [0, .6, .7, .8, .9, .9],  # crosses at 10 and stays
        [0, .6, .4, .6, .7, .8],  # crosses at 10 but dips: first full window starts at 30
        [0, 0, 0, 0, .6, .7],  # crosses in the last 2 evaluations: censored
        [0, 0, 0, 0, 0, 0],  # never
        [.5, .5, .5, .5, .5, .5],  # exactly at the threshold from the start
    ])
    t, o = A.time_to_threshold(STEPS, r, 0.5)
    np.testing.assert_array_equal(t, [10, 30, 50, 50, 0])
    np.testing.assert_array_equal(o, [True, True, False, False, True])
    t1, o1 = A.time_to_threshold(STEPS, r, 0.5, consecutive=1)
    np.testing.assert_array_equal(t1, [10, 10, 40, 50, 0])
    np.testing.assert_array_equal(o1, [True, True, True, False, True])
    t7, o7 = A.time_to_threshold(STEPS, r, 0.5, consecutive=7)  # longer than the grid
    assert not o7.any() and np.all(t7 == 50)
    assert A.fraction_solved(o) == pytest.approx(0.6)


# ----------------------------------------------------------------------------- Kaplan-Meier
def _scipy_sf(t, o):
    return st.ecdf(st.CensoredData(uncensored=t[o], right=t[~o])).sf


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kaplan_meier_matches_scipy_with_ties(seed):
    rng = np.random.default_rng(seed)
    t = rng.integers(0, 12, size=60).astype(float)  # many ties, incl. event/censoring ties
    o = rng.random(60) < 0.6
    km = A.kaplan_meier(t, o)
    sf = _scipy_sf(t, o)
    np.testing.assert_allclose(km.times, sf.quantiles)
    np.testing.assert_allclose(km.survival, sf.probabilities, rtol=1e-12)
    q = np.linspace(-1, 14, 151)
    np.testing.assert_allclose(A.survival_at(km, q), sf.evaluate(q), rtol=1e-12)


def test_km_median_and_rmst_hand_worked():
    # S: 1 on [0,1), 5/6 on [1,2), 2/3 on [2,3), 4/9 on [3,5), 0 from 5 (the tie at 2: the censored
    # run is still at risk when the event at 2 happens)
    t = np.array([1, 2, 2, 3, 4, 5.0])
    o = np.array([1, 1, 0, 1, 0, 1], bool)
    assert A.km_median(t, o) == 3.0
    assert A.restricted_mean(t, o, 5) == pytest.approx(61 / 18)
    assert A.restricted_mean(t, o, 2.5) == pytest.approx(13 / 6)
    assert A.restricted_mean(t, o, 0.5) == pytest.approx(0.5)
    assert A.km_median([1, 2, 3, 4.0], [1, 1, 1, 1]) == 2.0  # S(2) = 0.5 exactly
    assert A.km_median([1, 2, 3.0], [1, 0, 0]) == np.inf  # S stays at 2/3
    assert A.km_median([5, 5.0], [0, 0]) == np.inf


def test_rmst_vs_integrated_scipy_sf_and_uncensored_mean():
    rng = np.random.default_rng(3)
    t = np.round(rng.exponential(30, size=80), 1)
    o = rng.random(80) < 0.7
    tau = 45.0
    sf = _scipy_sf(t, o)
    knots = np.concatenate([[0.0], sf.quantiles[sf.quantiles < tau], [tau]])
    ref = np.sum(np.diff(knots) * sf.evaluate(knots[:-1]))
    assert A.restricted_mean(t, o, tau) == pytest.approx(ref, rel=1e-12)
    ones = np.ones(80, bool)
    assert A.restricted_mean(t, ones, tau) == pytest.approx(np.minimum(t, tau).mean())


def test_rmst_event_at_zero():
    assert A.restricted_mean([0, 0, 10.0], [1, 1, 1], 10) == pytest.approx(10 / 3)


# ----------------------------------------------------------------------------- aggregates
@pytest.mark.parametrize("n", list(range(1, 14)) + [40])
def test_iqm_matches_scipy_trim_mean(n):
    x = np.random.default_rng(n).normal(size=n)
    assert A.iqm(x) == pytest.approx(st.trim_mean(x, 0.25), rel=1e-12)


def test_iqm_axis_and_known_value():
    x = np.random.default_rng(0).normal(size=(9, 5))
    np.testing.assert_allclose(A.iqm(x, axis=0), st.trim_mean(x, 0.25, axis=0))
    np.testing.assert_allclose(A.iqm(x, axis=1), st.trim_mean(x, 0.25, axis=1))
    assert A.iqm(x) == pytest.approx(st.trim_mean(x, 0.25, axis=None))
    assert A.iqm([100, 1, 2, 3, 4, 5, 6, -100]) == pytest.approx(3.5)


@pytest.mark.parametrize("seed", [0, 1])
def test_probability_of_improvement_vs_mannwhitneyu(seed):
    rng = np.random.default_rng(seed)
    x, y = rng.integers(0, 6, size=17).astype(float), rng.integers(1, 7, size=11).astype(float)
    ref = st.mannwhitneyu(x, y).statistic / (x.size * y.size)
    assert A.probability_of_improvement(x, y) == pytest.approx(ref, rel=1e-12)
    assert A.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert A.probability_of_improvement(x + 100, y) == 1.0


def test_probability_of_improvement_per_stratum():
    rng = np.random.default_rng(5)
    x, y = rng.normal(size=9), rng.normal(size=12)
    sx, sy = np.repeat([0, 1, 2], 3), np.repeat([0, 1, 2], 4)
    ref = np.mean([st.mannwhitneyu(x[sx == i], y[sy == i]).statistic / 12 for i in range(3)])
    assert A.probability_of_improvement(x, y, sx, sy) == pytest.approx(ref)
    ci = A.probability_of_improvement_ci(x, y, sx, sy, n_boot=300, seed=0)
    assert ci.lo <= ci.estimate <= ci.hi
    with pytest.raises(ValueError, match="strata_x ids"):
        A.probability_of_improvement(x, y, sx, np.repeat([0, 1, 3], 4))


def test_performance_profile():
    x = np.array([0.1, 0.5, 0.5, 0.9])
    np.testing.assert_allclose(A.performance_profile(x, [0, 0.5, 1]), [1, 0.25, 0])
    ci = A.performance_profile_ci(x, [0, 0.3, 0.7], n_boot=300, seed=1)
    assert np.all(ci.lo <= ci.estimate) and np.all(ci.estimate <= ci.hi)
    assert ci.lo[0] == ci.hi[0] == 1.0  # every resample is above 0


def test_stratified_bootstrap_respects_strata_and_seed():
    strata = np.array([0] * 3 + [1] * 7)
    x = strata.astype(float)  # value = stratum id: any stratified resample has mean exactly 0.7
    ci = A.stratified_bootstrap_ci(x, strata, np.mean, n_boot=500, seed=0)
    assert ci.estimate == pytest.approx(0.7)
    assert ci.lo == pytest.approx(0.7) and ci.hi == pytest.approx(0.7)
    pooled = A.stratified_bootstrap_ci(x, None, np.mean, n_boot=500, seed=0)
    assert pooled.hi - pooled.lo > 0.2  # ignoring strata would mix them
    idx = A.stratified_resample_indices(strata, 200, np.random.default_rng(0))
    assert np.all(strata[idx] == strata[None, :])  # run slots keep their stratum
    again = A.stratified_bootstrap_ci(x, None, np.mean, n_boot=500, seed=0)
    np.testing.assert_array_equal(again.samples, pooled.samples)
    other = A.stratified_bootstrap_ci(x, None, np.mean, n_boot=500, seed=1)
    assert not np.array_equal(other.samples, pooled.samples)


def test_bootstrap_ci_contains_estimate_and_matches_scipy():
    x = np.random.default_rng(7).normal(size=40)
    n_boot = 4000
    ci = A.stratified_bootstrap_ci(x, None, np.mean, n_boot=n_boot, seed=0)
    assert ci.lo < ci.estimate < ci.hi
    seed_kw = "rng" if "rng" in inspect.signature(st.bootstrap).parameters else "random_state"  # scipy < 1.15
    ref = st.bootstrap((x,), np.mean, n_resamples=n_boot, method="percentile", confidence_level=0.95,
                       **{seed_kw: np.random.default_rng(1)}).confidence_interval
    # two Monte-Carlo estimates of the same 2.5/97.5 % quantiles of the bootstrap distribution of the mean
    # (~N(mean, se^2)): each has sd ~ sqrt(p(1-p)/B)/phi(1.96) * se ~ 0.04 se for B=4000; allow ~6 sd of
    # their difference
    se = x.std() / np.sqrt(x.size)
    assert abs(ci.lo - ref.low) < 0.35 * se and abs(ci.hi - ref.high) < 0.35 * se
    assert ci.hi - ci.lo == pytest.approx(2 * 1.96 * se, rel=0.15)


def test_restricted_mean_batched_rows_match_scipy():
    rng = np.random.default_rng(11)
    t = rng.integers(0, 15, size=(6, 40)).astype(float)  # ties, incl. event/censoring ties and t = 0
    o = rng.random((6, 40)) < 0.6
    got = A.restricted_mean_batched(t, o, 12.0)
    for row, (tr, orow) in enumerate(zip(t, o)):
        sf = _scipy_sf(tr, orow)
        knots = np.concatenate([[0.0], sf.quantiles[(sf.quantiles > 0) & (sf.quantiles < 12.0)], [12.0]])
        assert got[row] == pytest.approx(np.sum(np.diff(knots) * sf.evaluate(knots[:-1])), rel=1e-12)
    with pytest.raises(ValueError, match="same non-empty"):
        A.restricted_mean_batched(t, o[:, :3], 12.0)


def _clustered(rng, k, runs):
    """k clusters of ``runs`` runs each, shuffled: values (k * runs,), cluster ids (k * runs,)."""
    c = rng.permutation(np.repeat(np.arange(k), runs))
    return rng.normal(size=c.size) + 0.3 * c, c


def test_cluster_bootstrap_batched_equals_per_resample():
    rng = np.random.default_rng(5)
    (x, cx), (y, cy) = _clustered(rng, 7, 3), _clustered(rng, 7, 2)
    y = np.round(y, 1)  # ties between the methods
    x[:3] = y[:3]
    poi = lambda a, b, ca, cb: A.probability_of_improvement(a, b, ca, cb)  # noqa: E731
    slow = A.cluster_bootstrap_ci((x, y), (cx, cy), poi, n_boot=300, seed=2)
    fast = A.cluster_bootstrap_ci((x, y), (cx, cy), poi, n_boot=300, seed=2,
                                  batched=A.probability_of_improvement_clusters)
    np.testing.assert_array_equal(fast.samples, slow.samples)
    assert (fast.estimate, fast.lo, fast.hi) == (slow.estimate, slow.lo, slow.hi)
    assert slow.hi - slow.lo > 0.05  # the resamples vary
    # RMST ratio of (time, observed) pairs, and the IQM
    tx = np.column_stack([rng.integers(0, 9, x.size), rng.random(x.size) < 0.7]).astype(float)
    ty = np.column_stack([rng.integers(0, 9, y.size), rng.random(y.size) < 0.7]).astype(float)
    def ratio(a, b, ca, cb):
        return A.restricted_mean(a[:, 0], a[:, 1] > 0.5, 8.0) / A.restricted_mean(b[:, 0], b[:, 1] > 0.5, 8.0)

    def ratios(a, b):  # (B, K, r, 2) each
        rm = lambda d: A.restricted_mean_batched(d[..., 0].reshape(len(d), -1),  # noqa: E731
                                                 d[..., 1].reshape(len(d), -1) > 0.5, 8.0)
        return rm(a) / rm(b)

    slow = A.cluster_bootstrap_ci((tx, ty), (cx, cy), ratio, n_boot=300, seed=3)
    fast = A.cluster_bootstrap_ci((tx, ty), (cx, cy), ratio, n_boot=300, seed=3, batched=ratios)
    np.testing.assert_allclose(fast.samples, slow.samples, rtol=1e-13)
    slow = A.cluster_bootstrap_ci((x,), (cx,), lambda a, c: A.iqm(a), n_boot=300)
    fast = A.cluster_bootstrap_ci((x,), (cx,), lambda a, c: A.iqm(a), n_boot=300,
                                  batched=lambda a: A.iqm(a.reshape(len(a), -1), axis=1))
    np.testing.assert_allclose(fast.samples, slow.samples, rtol=1e-13)


def test_cluster_bootstrap_resamples_whole_clusters_and_falls_back():
    rng = np.random.default_rng(6)
    x, c = _clustered(rng, 5, 2)
    x = c.astype(float)  # value = cluster id

    def whole(a):  # every drawn cluster contributes its 2 runs, both of that cluster
        assert a.shape == (50, 5, 2) and np.all(a[..., 0] == a[..., 1])
        return a.mean(axis=(1, 2))

    ci = A.cluster_bootstrap_ci((x,), (c,), lambda a, cc: a.mean(), n_boot=50, batched=whole)
    assert ci.estimate == pytest.approx(2.0) and ci.hi - ci.lo > 0.5
    uneven = np.append(x, 4.0), np.append(c, 4)  # cluster 4 holds 3 runs: the per-resample path

    def never(a):
        raise AssertionError("batched statistic called with uneven clusters")

    ci = A.cluster_bootstrap_ci((uneven[0],), (uneven[1],), lambda a, cc: a.mean(), n_boot=50, batched=never)
    assert ci.samples.shape == (50,)


def test_percentile_ci_handles_inf_and_nan_samples():
    smp = np.array([1.0, 2, 3, np.inf, np.inf, np.nan])
    ci = A.percentile_ci(2.0, smp[:, None], alpha=0.5)
    assert ci.n_undefined[0] == 1
    assert np.isfinite(ci.lo[0]) and ci.hi[0] == np.inf


# ----------------------------------------------------------------------------- speed-up
def _synthetic_times(rng, n_inst=6, seeds=5):
    strata = np.repeat(np.arange(n_inst), seeds)
    t_new = (rng.integers(2, 20, size=strata.size) * 1000).astype(float)
    return strata, t_new


@pytest.mark.parametrize("stat", ["rmst", "median"])
def test_speedup_exactly_two(stat):
    strata, t_new = _synthetic_times(np.random.default_rng(0))
    obs = np.ones(t_new.size, bool)
    t_base = 2 * t_new
    ci = A.speedup(t_base, obs, strata, t_new, obs, strata, stat=stat, tau=1e6, n_boot=500, seed=0)
    assert ci.estimate == pytest.approx(2.0)
    assert ci.lo < 2.0 < ci.hi and ci.lo > 1.0
    assert int(ci.n_undefined) == 0


def test_speedup_from_curves_with_censoring():
    # new method reaches the threshold at step k, the baseline at 2k; 1/3 of baseline runs never do
    steps = np.arange(0, 101) * 1000.0
    k = np.tile([10, 15, 20, 25, 30, 35], 3)
    strata = np.repeat(np.arange(3), 6)
    new = (np.arange(101)[None, :] >= k[:, None]).astype(float)
    base = (np.arange(101)[None, :] >= 2 * k[:, None]).astype(float)
    base[::3] = 0.0
    tn, on = A.time_to_threshold(steps, new, 0.5)
    tb, ob = A.time_to_threshold(steps, base, 0.5)
    np.testing.assert_array_equal(tn, k * 1000.0)
    assert A.fraction_solved(ob) == pytest.approx(2 / 3)
    ci = A.speedup(tb, ob, strata, tn, on, strata, stat="rmst", n_boot=300, seed=0)
    assert ci.estimate > 2.0  # censored baseline runs count as at least tau = 100k steps
    med = A.speedup(tb, ob, strata, tn, on, strata, stat="median", n_boot=300, seed=0)
    assert med.lo <= med.estimate <= med.hi


def test_speedup_infinite_medians():
    t = np.array([5.0, 5, 5])
    never, always = np.zeros(3, bool), np.ones(3, bool)
    assert A.speedup(t, never, None, t, always, None, stat="median", n_boot=20).estimate == np.inf
    assert A.speedup(t, always, None, t, never, None, stat="median", n_boot=20).estimate == 0.0
    both = A.speedup(t, never, None, t, never, None, stat="median", n_boot=20)
    assert np.isnan(both.estimate) and int(both.n_undefined) == 20


# ----------------------------------------------------------------------------- circular
def test_circular_variance_vs_scipy_and_weights():
    rng = np.random.default_rng(0)
    a = rng.vonmises(1.0, 2.0, size=500)
    assert A.circular_variance(a) == pytest.approx(st.circvar(a), rel=1e-10)
    w = rng.integers(1, 4, size=500)
    assert A.circular_variance(a, w) == pytest.approx(st.circvar(np.repeat(a, w)), rel=1e-10)
    assert A.circular_variance([0.3, 0.3 + 2 * np.pi]) == pytest.approx(0.0, abs=1e-12)


def test_circular_entropy():
    rng = np.random.default_rng(1)
    uni = rng.uniform(-np.pi, np.pi, size=200_000)
    assert A.circular_entropy(uni) == pytest.approx(np.log(2 * np.pi), abs=0.01)
    conc = rng.vonmises(0.0, 50.0, size=20_000)
    assert A.circular_entropy(conc) < np.log(2 * np.pi) - 1.5
    # weights select one of two well separated clusters: entropy drops
    two = np.concatenate([rng.vonmises(-2, 50, 5000), rng.vonmises(2, 50, 5000)])
    w = np.r_[np.ones(5000), np.zeros(5000)]
    assert A.circular_entropy(two, w) == pytest.approx(A.circular_entropy(two) - np.log(2), abs=0.05)


def test_density_statistics_vs_von_mises():
    grid = np.linspace(-np.pi, np.pi, 2048, endpoint=False)
    kappa = 4.0
    dens = np.exp(kappa * np.cos(grid - 0.5))  # unnormalised on purpose
    assert A.entropy_from_density(dens, grid) == pytest.approx(st.vonmises(kappa).entropy(), rel=1e-6)
    from scipy.special import i0, i1
    assert A.circular_variance_from_density(dens, grid) == pytest.approx(1 - i1(kappa) / i0(kappa), rel=1e-6)
    both = A.entropy_from_density(np.stack([dens, np.ones_like(grid)]), grid)
    assert both[1] == pytest.approx(np.log(2 * np.pi))


# ----------------------------------------------------------------------------- figures
@pytest.fixture(scope="module")
def plt():
    return A.figures.pyplot()


def _png_ok(path):
    assert path.exists() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figures_all_panels(plt, tmp_path):
    rng = np.random.default_rng(0)
    steps = np.linspace(0, 1e5, 11)
    strata = np.repeat(np.arange(2), 3)
    curves = {m: np.clip(np.linspace(0, 1, 11)[None] * f + 0.05 * rng.normal(size=(6, 11)), 0, 1)
              for m, f in (("LEP", 1.6), ("DDPG", 1.0))}
    fig, axes = plt.subplots(2, 3, figsize=(9, 5))
    cross = A.plot_learning_curves(axes[0, 0], steps, curves, thr=0.7)
    assert cross["LEP"] < cross["DDPG"]
    A.plot_learning_curves(axes[0, 1], steps, curves, thr=0.7, strata=strata, band="instance_std")
    finals = {m: A.final_returns(c, last=2) for m, c in curves.items()}
    A.plot_final_distributions(axes[0, 2], finals, thr=0.7)
    A.plot_final_distributions(axes[1, 0], finals, kind="violin")
    prof = A.plot_performance_profiles(axes[1, 1], finals, np.linspace(0, 1, 21),
                                       {m: strata for m in finals}, n_boot=50)
    assert prof["LEP"].shape == (21,)
    surv = {m: A.time_to_threshold(steps, c, 0.7) for m, c in curves.items()}
    kms = A.plot_survival(axes[1, 2], surv)
    assert set(kms) == {"LEP", "DDPG"}
    _png_ok(A.save_figure(fig, tmp_path / "sub" / "panels.png", dpi=40))
    plt.close(fig)
    assert not list((tmp_path / "sub").glob(".*tmp"))  # the atomic write left no temp file


def test_figure_circular_panels(plt, tmp_path):
    fig, axes = plt.subplots(1, 2)
    h = [1, 2, 5, 10]
    A.plot_circular_panels(axes, h, 0.9, {"analytic": [0.6, 0.4, 0.2, 0.1], "LSTM": [0.65, 0.45, 0.25, 0.1]},
                           {"analytic": 1.8}, [1.5, 1.2, 0.8, 0.5])
    _png_ok(A.save_figure(fig, tmp_path / "fig1.png", dpi=40))
    plt.close(fig)


# ----------------------------------------------------------------------------- bad input
S3 = np.array([0.0, 1, 2])
R23 = np.zeros((2, 3))


@pytest.mark.parametrize("call, match", [
    (lambda: A.time_to_threshold(S3, np.zeros(3), 0.5), "returns must be 2-D"),
    (lambda: A.time_to_threshold(np.array([0.0, 2, 1]), R23, 0.5), "strictly increasing"),
    (lambda: A.time_to_threshold(S3, np.zeros((2, 4)), 0.5), "4 grid points"),
    (lambda: A.time_to_threshold(S3, np.array([[0, np.nan, 0], [0, 0, 0]]), 0.5), "non-finite value nan"),
    (lambda: A.time_to_threshold(S3, R23, 0.5, consecutive=0), "consecutive must be an integer >= 1"),
    (lambda: A.time_to_threshold(S3, R23, np.nan), "thr must be finite"),
    (lambda: A.mean_curve_crossing(S3, R23, 0.5, stay=1.5), "stay"),
    (lambda: A.final_returns(R23, last=4), "last=4"),
    (lambda: A.restricted_mean([1.0, 2], [1, 1], 0), "tau must be finite and > 0"),
    (lambda: A.restricted_mean([1.0, 2], [1, 1], -3), "got -3"),
    (lambda: A.kaplan_meier([1.0, -2], [1, 1]), "times must be >= 0"),
    (lambda: A.kaplan_meier([1.0, 2], [1, 1, 0]), r"observed must have shape \(2,\)"),
    (lambda: A.kaplan_meier([1.0, 2], [1, 2]), "observed must be boolean"),
    (lambda: A.speedup([1.0], [1], None, [1.0], [1], None, stat="mean"), "stat must be one of"),
    (lambda: A.mean_and_spread(R23, strata=[0, 1, 2]), r"strata must have shape \(2,\)"),
    (lambda: A.mean_and_spread(R23, strata=[0.5, 1]), "integer instance ids"),
    (lambda: A.stratified_bootstrap_ci(np.ones(3), None, np.mean, alpha=1.5), "alpha"),
    (lambda: A.stratified_bootstrap_ci(np.ones(3), None, np.mean, n_boot=0), "n_boot"),
    (lambda: A.circular_variance([0.0, 1], [1.0, -1]), "weights must be >= 0"),
    (lambda: A.circular_entropy([0.0, 1], bins=0), "bins"),
    (lambda: A.entropy_from_density(np.ones(4), np.linspace(-np.pi, np.pi, 4)), "grid must be uniform"),
    (lambda: A.plot_learning_curves(None, S3, {"a": R23}, band="sem"), "band must be one of"),
])
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()
