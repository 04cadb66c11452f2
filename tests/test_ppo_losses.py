"""PPO's GAE and losses (lepjax.agents.ppo_losses) against straightforward numpy references, and
``ppo.loss`` as their composition."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax.agents import ppo
from lepjax.agents import ppo_losses as L

RNG = np.random.default_rng(0)


def _gae_reference(reward, value, done, stop, v_term, last_value, gamma, lam):
    """Backwards loop, one env at a time, every case spelled out."""
    T, E = reward.shape
    adv = np.zeros((T, E))
    for e in range(E):
        running = 0.0
        for t in reversed(range(T)):
            if done[t, e]:
                boot = 0.0 if stop[t, e] else v_term[t, e]
                running = 0.0  # no credit flows across an episode boundary
            else:
                boot = value[t + 1, e] if t + 1 < T else last_value[e]
            delta = reward[t, e] + gamma * boot - value[t, e]
            running = delta + gamma * lam * running
            adv[t, e] = running
    return adv, adv + value


def _f32(x):
    return jnp.asarray(x, jnp.float32)


@pytest.mark.parametrize("gamma, lam", [(0.99, 0.95), (0.9, 1.0), (0.5, 0.0)])
def test_gae_matches_a_numpy_loop(gamma, lam):
    T, E = 9, 4
    reward, value, v_term = RNG.normal(size=(3, T, E))
    last_value = RNG.normal(size=E)
    done = RNG.random((T, E)) < 0.3
    stop = done & (RNG.random((T, E)) < 0.5)  # some ends terminate, the others are time-limit cuts
    adv, ret = jax.jit(L.gae)(_f32(reward), _f32(value), done, stop, _f32(v_term), _f32(last_value), gamma, lam)
    want_adv, want_ret = _gae_reference(reward, value, done, stop, v_term, last_value, gamma, lam)
    np.testing.assert_allclose(adv, want_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, want_ret, rtol=1e-5, atol=1e-5)


def test_gae_by_hand():
    # one env, 3 steps, episode cut by the time limit at step 1 (bootstrap from V(terminal obs) = 10)
    reward, value = np.array([[1.0], [2.0], [3.0]]), np.array([[0.5], [1.0], [2.0]])
    done = np.array([[False], [True], [False]])
    adv, ret = L.gae(_f32(reward), _f32(value), done, np.zeros_like(done), _f32(np.full((3, 1), 10.0)),
                     _f32([4.0]), 0.5, 0.5)
    d2 = 3.0 + 0.5 * 4.0 - 2.0  # 3.0
    d1 = 2.0 + 0.5 * 10.0 - 1.0  # 6.0, and the episode ends: nothing from step 2
    d0 = 1.0 + 0.5 * 1.0 - 0.5  # 1.0
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [d0 + 0.25 * d1, d1, d2])
    np.testing.assert_allclose(ret, np.asarray(adv) + value)
    # the same step terminating instead: no bootstrap
    adv_t, _ = L.gae(_f32(reward), _f32(value), done, done, _f32(np.full((3, 1), 10.0)), _f32([4.0]), 0.5, 0.5)
    assert float(adv_t[1, 0]) == pytest.approx(2.0 - 1.0)


def test_normalize_advantages():
    adv = RNG.normal(2.0, 3.0, size=64)
    np.testing.assert_allclose(L.normalize_advantages(_f32(adv)), (adv - adv.mean()) / (adv.std() + L.ADV_EPS),
                               rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("clip", [0.1, 0.2, 0.5])
def test_policy_loss_matches_numpy(clip):
    logp, old_logp = RNG.normal(-1.0, 0.3, size=(2, 128))
    adv = RNG.normal(size=128)
    pg, info = L.policy_loss(_f32(logp), _f32(old_logp), _f32(adv), clip)
    ratio = np.exp(logp - old_logp)
    per = [max(-a * r, -a * min(max(r, 1 - clip), 1 + clip)) for a, r in zip(adv, ratio)]
    assert float(pg) == pytest.approx(np.mean(per), rel=1e-5, abs=1e-6)
    assert float(info["approx_kl"]) == pytest.approx(0.5 * np.mean((logp - old_logp) ** 2), rel=1e-5)
    assert float(info["clipfrac"]) == pytest.approx(np.mean(np.abs(ratio - 1) > clip), abs=1e-6)
    assert 0 < float(info["clipfrac"]) < 1  # both branches of the clip are exercised


def test_policy_loss_gradient_vanishes_outside_the_clip():
    # ratio 1.5 with a positive advantage: clipped at 1.2, no gradient; with a negative one it counts
    logp, old = jnp.log(jnp.array([1.5, 1.5])), jnp.zeros(2)
    g = jax.grad(lambda lp: L.policy_loss(lp, old, jnp.array([1.0, -1.0]), 0.2)[0])(logp)
    np.testing.assert_allclose(g, [0.0, 0.5 * 1.5], rtol=1e-6)


@pytest.mark.parametrize("clipped", [True, False])
def test_value_loss_matches_numpy(clipped):
    v, old_v, ret = RNG.normal(size=(3, 100))
    clip = 0.2
    got = float(L.value_loss(_f32(v), _f32(old_v), _f32(ret), clip, clipped=clipped))
    if clipped:
        v_clip = old_v + np.clip(v - old_v, -clip, clip)
        want = 0.5 * np.mean(np.maximum((v - ret) ** 2, (v_clip - ret) ** 2))
    else:
        want = 0.5 * np.mean((v - ret) ** 2)
    assert got == pytest.approx(want, rel=1e-5)


def test_log_prob_and_entropy_of_the_diagonal_gaussian():
    mean, log_std, action = RNG.normal(size=(3, 5, 3))
    want = np.sum(-0.5 * ((action - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * math.log(2 * math.pi), -1)
    np.testing.assert_allclose(L.log_prob(_f32(mean), _f32(log_std), _f32(action)), want, rtol=1e-5, atol=1e-5)
    ls = log_std[0]
    assert float(L.entropy(_f32(ls))) == pytest.approx(np.sum(0.5 * np.log(2 * math.pi * math.e * np.exp(2 * ls))),
                                                        rel=1e-5)


def test_ppo_loss_is_the_composition_of_the_pieces():
    cfg = ppo.make_config("baselines", hidden=(8,), n_steps=16, n_minibatches=1, total_steps=16, eval_every=16)
    hp = ppo.make_hparams(cfg, ent_coef=0.01)
    k1, k2 = jax.random.split(jax.random.key(0))
    params = {"policy": ppo.policy_init(k1, cfg, 3, 2), "value": ppo.value_init(k2, cfg, 3)}
    params["policy"]["log_std"] = jnp.array([-0.3, 0.2])
    B = 16
    mb = {"obs": _f32(RNG.normal(size=(B, 3))), "action": _f32(RNG.normal(size=(B, 2))),
          "logp": _f32(RNG.normal(-2.0, 0.5, size=B)), "value": _f32(RNG.normal(size=B)),
          "adv": _f32(RNG.normal(size=B)), "ret": _f32(RNG.normal(size=B))}
    total, info = ppo.loss(cfg, params, hp, mb)
    logp = L.log_prob(ppo.policy_mean(params["policy"], mb["obs"]), params["policy"]["log_std"], mb["action"])
    pg, _ = L.policy_loss(logp, mb["logp"], L.normalize_advantages(mb["adv"]), hp.clip)
    vf = L.value_loss(ppo.value_apply(params["value"], mb["obs"]), mb["value"], mb["ret"], hp.clip)
    ent = L.entropy(params["policy"]["log_std"])
    assert float(info["pg_loss"]) == pytest.approx(float(pg)) and float(info["vf_loss"]) == pytest.approx(float(vf))
    assert float(total) == pytest.approx(float(pg - 0.01 * ent + 0.5 * vf), rel=1e-6)
    assert set(info) == {"pg_loss", "vf_loss", "entropy", "approx_kl", "clipfrac"}
