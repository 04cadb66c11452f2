"""Exploration processes: statistics against closed forms, Baselines conventions, vmap/jit, validation."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax.exploration import (
    NOISE_NAMES, GaussianParams, GSDEState, OUState, default_params, make_noise, param_noise,
    stack_params,
)

OBS = 6  # observation size used throughout
EP = 64  # colored-noise episode length used by the generic tests
STATIC = {
    "pink": {"episode_length": EP},
    "colored": {"episode_length": EP},
    "gsde": {"feature_size": OBS, "sde_sample_freq": 5},
}
LANE_SIGMAS = (0.05, 0.2, 0.5, 1.0)


def _rollout(noise, params, key, obs_seq, episode):
    """noise over len(obs_seq) steps, reset every ``episode`` steps; (T, action_size)."""
    k_init, k_run = jax.random.split(key)
    state = noise.init(k_init, params)

    def step(state, inp):
        i, obs, k = inp
        k_reset, k_sample = jax.random.split(k)
        t = i % episode
        fresh = noise.reset(k_reset, state, params)
        state = jax.tree.map(lambda a, b: jnp.where((t == 0) & (i > 0), a, b), fresh, state)
        eps, state = noise.sample(k_sample, state, obs, t, params)
        return state, eps

    steps = jnp.arange(obs_seq.shape[0])
    _, out = jax.lax.scan(step, state, (steps, obs_seq, jax.random.split(k_run, obs_seq.shape[0])))
    return out


def _lane_params(name):
    if name == "none":
        return [default_params("none") for _ in LANE_SIGMAS]
    return [default_params(name, sigma=s) for s in LANE_SIGMAS]


@pytest.mark.parametrize("name", NOISE_NAMES)
def test_vmap_over_lanes_equals_each_lane_alone(name):
    action_size, steps = 3, 2 * EP + 7
    noise = make_noise(name, action_size, **STATIC.get(name, {}))
    params_list = _lane_params(name)
    keys = jax.random.split(jax.random.key(1), len(params_list))
    obs = jax.random.normal(jax.random.key(2), (len(params_list), steps, OBS))
    run = lambda p, k, o: _rollout(noise, p, k, o, EP)  # noqa: E731
    batched = jax.jit(jax.vmap(run))(stack_params(params_list), keys, obs)
    assert batched.shape == (len(params_list), steps, action_size)
    single = jax.jit(run)
    for lane, p in enumerate(params_list):
        np.testing.assert_allclose(batched[lane], single(p, keys[lane], obs[lane]), rtol=1e-5, atol=1e-6)
    if name in ("none", "param_noise"):
        assert np.all(np.asarray(batched) == 0.0)  # param noise acts through the actor's weights
    else:
        rms = np.sqrt(np.mean(np.asarray(batched) ** 2, axis=(1, 2)))
        assert np.all(np.diff(rms) > 0), rms  # each lane uses its own sigma


# --- Gaussian ---------------------------------------------------------------------------------------


def test_gaussian_mean_zero_std_sigma():
    action_size, n = 3, 20000
    noise = make_noise("gaussian", action_size)
    params = stack_params(_lane_params("gaussian"))

    def draws(p, key):
        state = noise.init(key, p)
        return jax.vmap(lambda k: noise.sample(k, state, jnp.zeros(OBS), 0, p)[0])(jax.random.split(key, n))

    x = np.asarray(jax.jit(jax.vmap(draws))(params, jax.random.split(jax.random.key(3), 4)))
    sigma = np.array(LANE_SIGMAS)
    np.testing.assert_allclose(x.std(axis=(1, 2)), sigma, rtol=0.02)
    assert np.all(np.abs(x.mean(axis=(1, 2))) < 4 * sigma / np.sqrt(n * action_size))


# --- Ornstein-Uhlenbeck -----------------------------------------------------------------------------


def test_ou_first_sample_and_reset_follow_baselines():
    noise = make_noise("ou", 4)
    params = default_params("ou", sigma=0.3, mu=0.2)
    state = noise.init(jax.random.key(0), params)
    assert np.array_equal(state.x, np.zeros(4))
    k = jax.random.key(5)
    x1, state = noise.sample(k, state, jnp.zeros(OBS), 0, params)
    expected = 0.15 * 0.2 * 0.01 + 0.3 * np.sqrt(0.01) * np.asarray(jax.random.normal(k, (4,)))
    np.testing.assert_allclose(x1, expected, rtol=1e-5, atol=1e-7)
    x2, state = noise.sample(jax.random.key(6), state, jnp.zeros(OBS), 1, params)
    assert not np.allclose(x2, x1)
    state = noise.reset(jax.random.key(7), state, params)
    assert np.array_equal(np.asarray(state.x), np.zeros(4))


def test_ou_stationary_variance_and_autocorrelation():
    # Lanes: Baselines' theta/dt (rho = 0.9985) and two with large theta*dt, where the discrete chain's
    # variance sigma^2 dt / (1 - rho^2) differs from the continuous sigma^2 / (2 theta) by 11 % and 33 %.
    lanes = [
        dict(sigma=0.2),
        dict(sigma=0.5),
        dict(sigma=0.3, theta=20.0, mu=0.3),
        dict(sigma=1.0, theta=1.0, dt=0.5),
    ]
    params_list = [default_params("ou", **kw) for kw in lanes]
    rho = np.array([1 - float(p.theta * p.dt) for p in params_list])
    var = np.array([float(p.sigma**2 * p.dt) for p in params_list]) / (1 - rho**2)
    mu = np.array([float(p.mu) for p in params_list])
    chains, steps, lags = 1024, 3000, (1, 5, 50)
    noise = make_noise("ou", chains)  # one chain per action dimension

    def run(p, key, v):
        k0, k1 = jax.random.split(key)
        state = OUState(x=p.mu + jnp.sqrt(v) * jax.random.normal(k0, (chains,)))  # start at stationarity
        step = lambda s, k: noise.sample(k, s, jnp.zeros(OBS), 0, p)[::-1]  # noqa: E731
        return jax.lax.scan(step, state, jax.random.split(k1, steps))[1]

    xs = jax.jit(jax.vmap(run))(stack_params(params_list), jax.random.split(jax.random.key(11), 4), var)
    xs = np.asarray(xs) - mu[:, None, None]  # (lane, step, chain)
    # Standard errors of AR(1) sample moments over n = steps * chains draws; allow 5 of them.
    n = steps * chains
    se_mean = np.sqrt(var * (1 + rho) / (1 - rho) / n)
    se_var = np.sqrt(2 * (1 + rho**2) / (1 - rho**2) / n)  # relative
    assert np.all(np.abs(xs.mean(axis=(1, 2))) < 5 * se_mean), (xs.mean(axis=(1, 2)), se_mean)
    est_var = (xs**2).mean(axis=(1, 2))
    assert np.all(np.abs(est_var / var - 1) < 5 * se_var), (est_var / var - 1, se_var)
    continuous = np.array([float(p.sigma**2 / (2 * p.theta)) for p in params_list])
    assert np.all(np.abs(est_var[2:] / continuous[2:] - 1) > 0.08)  # the test tells the two formulas apart
    for k in lags:
        acf = (xs[:, :-k] * xs[:, k:]).mean(axis=(1, 2)) / est_var
        np.testing.assert_allclose(acf, rho**k, atol=0.006)  # observed errors < 2e-3


# --- colored / pink ---------------------------------------------------------------------------------


def _sequences(name, beta, sigma, n_draws, length, action_size, key):
    noise = make_noise(name, action_size, episode_length=length)
    params = default_params(name, beta=beta, sigma=sigma)

    def draw(k):
        state = noise.reset(k, noise.init(k, params), params)
        return jax.vmap(lambda t: noise.sample(k, state, jnp.zeros(OBS), t, params)[0])(jnp.arange(length))

    x = jax.jit(jax.vmap(draw))(jax.random.split(key, n_draws))  # (draw, t, action)
    return np.asarray(x).transpose(0, 2, 1).reshape(-1, length)  # (sequence, t)


def _spectral_slope(seqs):
    power = (np.abs(np.fft.rfft(seqs, axis=1)) ** 2).mean(axis=0)
    f = np.fft.rfftfreq(seqs.shape[1])
    sel = slice(1, len(f) - 1)  # drop DC and Nyquist
    return np.polyfit(np.log(f[sel]), np.log(power[sel]), 1)[0]


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_colored_spectrum_slope_and_variance(beta):
    length, sigma = 256, 0.3
    seqs = _sequences("colored", beta, sigma, 256, length, 8, jax.random.key(int(beta) + 20))
    assert abs(_spectral_slope(seqs) + beta) < 0.05
    np.testing.assert_allclose(seqs.var(), sigma**2, rtol=0.05)  # unit variance x sigma
    np.testing.assert_allclose((seqs[:, 0] ** 2).mean(), sigma**2, rtol=0.15)  # every step, t = 0 too
    if beta == 0.0:  # white: no correlation between neighbours
        assert abs((seqs[:, :-1] * seqs[:, 1:]).mean() / seqs.var()) < 0.02


def test_pink_defaults_reset_and_indexing():
    assert float(default_params("pink").beta) == 1.0
    length, action_size = 50, 3
    noise = make_noise("pink", action_size, episode_length=length)
    params = default_params("pink", sigma=0.4)
    state = noise.init(jax.random.key(0), params)
    assert state.sequence.shape == (length, action_size)
    for t in (0, 17, length - 1):
        eps, same = noise.sample(jax.random.key(9), state, jnp.zeros(OBS), t, params)
        np.testing.assert_allclose(eps, 0.4 * state.sequence[t], rtol=1e-6)
        assert same is state
    eps_wrap, _ = noise.sample(jax.random.key(9), state, jnp.zeros(OBS), length + 3, params)
    np.testing.assert_allclose(eps_wrap, 0.4 * state.sequence[3], rtol=1e-6)
    new = noise.reset(jax.random.key(1), state, params)
    assert not np.allclose(new.sequence, state.sequence)
    again = noise.reset(jax.random.key(1), state, params)
    np.testing.assert_array_equal(new.sequence, again.sequence)
    seqs = _sequences("pink", 1.0, 1.0, 128, 256, 8, jax.random.key(30))
    assert abs(_spectral_slope(seqs) + 1.0) < 0.05


# --- adaptive parameter noise -----------------------------------------------------------------------


def _actor_params(key):
    k = jax.random.split(key, 6)
    return {
        "layers": [
            {"w": jax.random.normal(k[0], (64, 64)), "b": jax.random.normal(k[1], (64,))},
            {"w": jax.random.normal(k[2], (64, 64)), "b": jnp.zeros(64)},
        ],
        "LayerNorm_0": {"scale": jnp.ones(64), "offset": jnp.zeros(64)},
        "ln": [{"scale": jax.random.normal(k[3], (64,))}],
        "norms": {"ln1_scale": jnp.ones(64), "layer_norm_bias": jnp.zeros(64)},
        "step": jnp.array(3, jnp.int32),
    }


def test_param_noise_perturbs_only_non_layer_norm_leaves():
    actor = _actor_params(jax.random.key(0))
    stddev = jnp.float32(0.3)
    out = jax.jit(param_noise.perturb_params)(jax.random.key(1), actor, stddev)
    pairs = zip(actor["layers"], out["layers"])
    diffs = [np.asarray(new[n] - old[n]) for old, new in pairs for n in ("w", "b")]
    assert all(np.all(d != 0) for d in diffs)  # every entry of every dense leaf is perturbed
    pooled = np.concatenate([d.ravel() for d in diffs])  # 8320 draws: relative se of the std 0.8 %
    np.testing.assert_allclose(pooled.std(), 0.3, rtol=0.04)
    assert abs(pooled.mean()) < 4 * 0.3 / np.sqrt(pooled.size)
    assert not np.allclose(diffs[0], diffs[2])  # independent noise per leaf
    untouched_paths = (
        ("LayerNorm_0", "scale"),
        ("LayerNorm_0", "offset"),
        ("norms", "ln1_scale"),
        ("norms", "layer_norm_bias"),
        ("step",),
    )
    for untouched in untouched_paths:
        a, b = actor, out
        for part in untouched:
            a, b = a[part], b[part]
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(out["ln"][0]["scale"], actor["ln"][0]["scale"])


def test_param_noise_skips_layer_norm_of_lepjax_mlp():
    from lepjax.nn import mlp_init

    actor = mlp_init(jax.random.key(0), (OBS, 64, 64, 3), layer_norm=True)  # hidden: w, b, ln_scale, ln_bias
    out = param_noise.perturb_params(jax.random.key(1), actor, jnp.float32(0.1))
    for layer, new in zip(actor, out):
        for name in layer:
            same = np.array_equal(layer[name], new[name])
            assert same == name.startswith("ln_"), name


def test_param_noise_interface_and_adaptation_rule():
    noise = make_noise("param_noise", 2)
    params = default_params("param_noise", sigma=0.2)
    assert float(params.initial_stddev) == pytest.approx(0.2)  # Baselines "adaptive-param_0.2"
    state = noise.init(jax.random.key(0), params)
    assert float(state.stddev) == pytest.approx(0.2)
    eps, state2 = noise.sample(jax.random.key(1), state, jnp.ones(OBS), 0, params)
    np.testing.assert_array_equal(eps, np.zeros(2))
    assert noise.reset(jax.random.key(2), state2, params) is state2
    # distance below / equal to / above the target: grow, grow (Baselines' else branch), shrink
    for distance, factor in ((0.05, 1.01), (0.2, 1.01), (0.3, 1 / 1.01)):
        new = param_noise.adapt(state, jnp.float32(distance), params)
        assert float(new.stddev) == pytest.approx(0.2 * factor, rel=1e-6)
    lanes = stack_params([default_params("param_noise", sigma=s) for s in LANE_SIGMAS])
    states = jax.vmap(noise.init)(jax.random.split(jax.random.key(3), 4), lanes)
    new = jax.jit(jax.vmap(param_noise.adapt))(states, jnp.full(4, 0.15), lanes)
    expected = np.array(LANE_SIGMAS) * np.where(0.15 > np.array(LANE_SIGMAS), 1 / 1.01, 1.01)
    np.testing.assert_allclose(new.stddev, expected, rtol=1e-6)
    a = jax.random.normal(jax.random.key(4), (64, 2))
    b = a + 0.1 * jax.random.normal(jax.random.key(5), (64, 2))
    rms = np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2))
    np.testing.assert_allclose(param_noise.action_distance(a, b), rms, rtol=1e-6)


def test_param_noise_adaptation_reaches_target_distance():
    """Closed loop on a linear actor a = W s + b, s ~ N(0, I): distance ~ stddev * sqrt(S + 1)."""
    obs_size, action_size, batch, target = 16, 4, 256, 0.1
    noise = make_noise("param_noise", action_size)
    params = default_params("param_noise", sigma=target, initial_stddev=0.5)
    actor = {"w": jax.random.normal(jax.random.key(0), (action_size, obs_size)), "b": jnp.zeros(action_size)}

    def step(state, key):
        k_obs, k_pert = jax.random.split(key)
        s = jax.random.normal(k_obs, (batch, obs_size))
        pert = param_noise.perturb_params(k_pert, actor, state.stddev)
        d = param_noise.action_distance(s @ actor["w"].T + actor["b"], s @ pert["w"].T + pert["b"])
        return param_noise.adapt(state, d, params), (state.stddev, d)

    state = noise.init(jax.random.key(1), params)
    keys = jax.random.split(jax.random.key(2), 500)
    _, (stddevs, dists) = jax.jit(lambda s: jax.lax.scan(step, s, keys))(state)
    np.testing.assert_allclose(np.mean(stddevs[-200:]), target / np.sqrt(obs_size + 1), rtol=0.1)
    np.testing.assert_allclose(np.mean(dists[-200:]), target, rtol=0.1)


# --- gSDE -------------------------------------------------------------------------------------------


def test_gsde_noise_is_linear_in_features():
    action_size = 3
    noise = make_noise("gsde", action_size, feature_size=OBS, sde_sample_freq=4)
    params = default_params("gsde", sigma=0.5)
    state = noise.init(jax.random.key(0), params)
    phi1, phi2 = jax.random.normal(jax.random.key(1), (2, OBS))
    sample = jax.jit(noise.sample)
    k = jax.random.key(2)
    n1, s1 = sample(k, state, phi1, 1, params)
    n2, _ = sample(k, state, phi2, 1, params)
    n12, _ = sample(k, state, 2.0 * phi1 - 3.0 * phi2, 1, params)
    np.testing.assert_array_equal(s1.matrix, state.matrix)  # t = 1 is not a resample step
    np.testing.assert_allclose(n1, phi1 @ state.matrix, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(n12, 2.0 * n1 - 3.0 * n2, rtol=1e-4, atol=1e-5)
    tanh_noise = make_noise("gsde", action_size, feature_size=OBS, feature_fn=jnp.tanh)
    n_tanh, _ = tanh_noise.sample(k, state, phi1, 1, params)
    np.testing.assert_allclose(n_tanh, jnp.tanh(phi1) @ state.matrix, rtol=1e-5, atol=1e-6)
    # exploration-matrix entries ~ N(0, sigma^2), per-action sigma scales the columns
    mats = jax.vmap(lambda kk: noise.init(kk, params).matrix)(jax.random.split(jax.random.key(3), 400))
    np.testing.assert_allclose(np.std(mats), 0.5, rtol=0.03)
    col = default_params("gsde", sigma=jnp.array([0.1, 1.0, 2.0]))
    mats = jax.vmap(lambda kk: noise.init(kk, col).matrix)(jax.random.split(jax.random.key(4), 400))
    np.testing.assert_allclose(np.std(mats, axis=(0, 1)), [0.1, 1.0, 2.0], rtol=0.05)


@pytest.mark.parametrize("freq", [-1, 4])
def test_gsde_matrix_resampled_on_reset_and_at_frequency(freq):
    noise = make_noise("gsde", 2, feature_size=OBS, sde_sample_freq=freq)
    params = default_params("gsde")
    state0 = noise.init(jax.random.key(0), params)

    def step(state, inp):
        t, k = inp
        _, state = noise.sample(k, state, jnp.ones(OBS), t, params)
        return state, state.matrix

    inputs = (jnp.arange(13), jax.random.split(jax.random.key(1), 13))
    _, mats = jax.jit(lambda s: jax.lax.scan(step, s, inputs))(state0)
    mats = np.concatenate([np.asarray(state0.matrix)[None], np.asarray(mats)])  # mats[i + 1] after step t = i
    changed = [t for t in range(13) if not np.array_equal(mats[t + 1], mats[t])]
    assert changed == ([] if freq == -1 else [4, 8, 12])
    reset = noise.reset(jax.random.key(2), GSDEState(matrix=jnp.asarray(mats[-1])), params)
    assert not np.allclose(reset.matrix, mats[-1])


# --- invalid configurations -------------------------------------------------------------------------


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="valid names") as err:
        make_noise("brownian", 2)
    assert all(name in str(err.value) for name in NOISE_NAMES)
    with pytest.raises(ValueError, match="unknown exploration process"):
        default_params("epsilon_greedy")


@pytest.mark.parametrize("action_size", [0, -3, 2.5, True, "7", None])
@pytest.mark.parametrize("name", NOISE_NAMES)
def test_bad_action_size(name, action_size):
    with pytest.raises(ValueError, match="action_size"):
        make_noise(name, action_size, **STATIC.get(name, {}))


@pytest.mark.parametrize(
    "name, overrides, match",
    [
        ("gaussian", dict(sigma=-0.1), "sigma"),
        ("gaussian", dict(sigma=float("nan")), "sigma"),
        ("ou", dict(sigma=-1.0), "sigma"),
        ("ou", dict(theta=0.0), "theta"),
        ("ou", dict(theta=-0.15), "theta"),
        ("ou", dict(dt=0.0), "dt"),
        ("ou", dict(theta=300.0), "theta \\* dt"),
        ("pink", dict(sigma=-0.2), "sigma"),
        ("colored", dict(beta=-0.5), "beta"),
        ("param_noise", dict(sigma=-0.1), "sigma"),
        ("param_noise", dict(initial_stddev=-1.0), "initial_stddev"),
        ("param_noise", dict(adoption_coefficient=0.99), "adoption_coefficient"),
        ("param_noise", dict(sigma=[0.1, 0.2]), "scalar"),
        ("gsde", dict(sigma=-0.01), "sigma"),
        ("gaussian", dict(sigma=np.ones((2, 2))), "shape"),
        ("ou", dict(simga=0.2), "simga"),
    ],
)
def test_bad_hyperparameters(name, overrides, match):
    with pytest.raises(ValueError, match=match):
        default_params(name, **overrides)


@pytest.mark.parametrize(
    "name, static, match",
    [
        ("colored", {}, "episode_length"),
        ("pink", {"episode_length": 1}, "episode_length"),
        ("pink", {"episode_length": 0}, "episode_length"),
        ("gsde", {}, "feature_size"),
        ("gsde", {"feature_size": 0}, "feature_size"),
        ("gsde", {"feature_size": 4, "sde_sample_freq": 0}, "sde_sample_freq"),
        ("gsde", {"feature_size": 4, "sde_sample_freq": -2}, "sde_sample_freq"),
        ("gsde", {"feature_size": 4, "feature_fn": "tanh"}, "feature_fn"),
        ("gaussian", {"episode_length": 10}, "episode_length"),
    ],
)
def test_bad_static_settings(name, static, match):
    with pytest.raises(ValueError, match=match):
        make_noise(name, 2, **static)


def test_bad_params_or_inputs_at_init_and_sample():
    noise = make_noise("gaussian", 2)
    with pytest.raises(ValueError, match="shape"):
        noise.init(jax.random.key(0), GaussianParams(sigma=jnp.ones(3)))
    with pytest.raises(ValueError, match="sigma"):
        noise.init(jax.random.key(0), GaussianParams(sigma=jnp.float32(-1.0)))
    gsde = make_noise("gsde", 2, feature_size=OBS)
    state = gsde.init(jax.random.key(0), default_params("gsde"))
    with pytest.raises(ValueError, match="shape"):
        gsde.sample(jax.random.key(1), state, jnp.ones(OBS + 1), 0, default_params("gsde"))
    pink = make_noise("pink", 2, episode_length=8)
    pstate = pink.init(jax.random.key(0), default_params("pink"))
    with pytest.raises(ValueError, match="t must be >= 0"):
        pink.sample(jax.random.key(1), pstate, jnp.ones(OBS), -1, default_params("pink"))
    with pytest.raises(ValueError, match="shapes differ"):
        param_noise.action_distance(jnp.ones((4, 2)), jnp.ones((4, 3)))
    with pytest.raises(ValueError, match="at least one"):
        stack_params([])


def test_switch_lane_equals_its_process_alone():
    """Each switch lane draws exactly what its branch draws alone (same keys), through resets; the
    branches' hyperparameters go to the selected branch only; bad branches are refused."""
    from lepjax.exploration import make_switch, switch

    procs = {"gaussian": make_noise("gaussian", 2), "ou": make_noise("ou", 2),
             "pink": make_noise("pink", 2, episode_length=6)}
    sw = make_switch(procs)
    assert sw.action_size == 2 and switch.branch_names(sw) == ("gaussian", "ou", "pink")
    keys = jax.random.split(jax.random.key(3), 14)
    obs = jnp.zeros(3)

    def run(proc, params):
        state, out = proc.init(keys[0], params), []
        for i in range(1, 13):
            if i == 7:
                state = proc.reset(keys[13], state, params)
            eps, state = proc.sample(keys[i], state, obs, jnp.asarray((i - 1) % 6), params)
            out.append(eps)
        return np.asarray(jnp.stack(out))

    lanes = [sw.make_params(branch=n, sigma=0.3) for n in procs]
    for name, p in zip(procs, lanes):
        alone = run(procs[name], default_params(name, sigma=0.3))
        np.testing.assert_array_equal(run(sw, p), alone)
        assert float(p.branches[list(procs).index(name)].sigma) == pytest.approx(0.3)
    others = lanes[0].branches[1]
    assert float(others.sigma) == pytest.approx(default_params("ou").sigma)
    stacked = stack_params(lanes)
    eps, _ = jax.vmap(sw.sample, in_axes=(None, 0, None, None, 0))(
        keys[1], jax.vmap(sw.init, in_axes=(None, 0))(keys[0], stacked), obs, jnp.asarray(0), stacked)
    assert eps.shape == (3, 2)
    with pytest.raises(ValueError, match="unknown branch 'brown'"):
        sw.make_params(branch="brown")
    with pytest.raises(ValueError, match="different action sizes"):
        make_switch({"a": make_noise("gaussian", 2), "b": make_noise("gaussian", 3)})
    with pytest.raises(ValueError, match="non-empty dict"):
        make_switch({})
    # defaults: every lane's copy of a branch is built with them, the lane's own overrides on top
    sw = make_switch(procs, defaults={"ou": {"sigma": 0.7}})
    assert float(sw.make_params(branch="gaussian").branches[1].sigma) == pytest.approx(0.7)
    assert float(sw.make_params(branch="ou", sigma=0.1).branches[1].sigma) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="defaults must map branch names"):
        make_switch(procs, defaults={"brown": {}})
    # the observation the branches take (LEP: the raw one) is the switch's; mixed ones are refused

    class Raw(type(procs["ou"])):
        __slots__ = ()
        obs_input = "raw"

    raw = Raw(*procs["ou"])
    assert make_switch({"a": raw, "b": raw}).obs_input == "raw" and not hasattr(sw, "obs_input")
    with pytest.raises(ValueError, match="different observations"):
        make_switch({"a": raw, "b": procs["gaussian"]})
