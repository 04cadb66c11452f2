"""The shared training loop (lepjax.agents.loop) with a toy agent on a toy environment: the curve is
the evaluation at the right points, chunks compose bit for bit, steps past the end are not
recorded, bad chunk sizes and configs raise; the config helpers; both agents use the loop."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax.agents import ddpg, loop, ppo
from lepjax.evaluation import evaluate
from lepjax.pytree import pytree_dataclass


class Line:
    """1-D point: x' = x + 0.1 a, reward -|x' - goal|, goal = params; 4-step episodes."""

    observation_size, action_size, episode_length, name = 1, 1, 4, "line"

    def reset(self, key, params):
        return jnp.zeros(1), jnp.zeros(1)

    def step(self, key, state, action, params):
        x = state + 0.1 * action
        return x, x, -jnp.abs(x[0] - params), jnp.asarray(False), {"terminated": jnp.asarray(False),
                                                                    "truncated": jnp.asarray(False)}


@dataclasses.dataclass(frozen=True)
class ToyConfig(loop.AgentConfig):
    CYCLE = "steps_per_cycle"
    steps_per_cycle: int = 10
    total_steps: int = 60
    eval_every: int = 20
    eval_episodes: int = 2

    def __post_init__(self):
        self.check_schedule("toy", f"{self.steps_per_cycle}")

    @property
    def cycle_steps(self):
        return self.steps_per_cycle


@pytree_dataclass
class ToyState:
    gain: jax.Array
    key: jax.Array
    env_steps: jax.Array
    curve: jax.Array
    env_params: jax.Array
    hparams: jax.Array


def _toy_trainer(config=ToyConfig()):
    def init(key, env_params, hp):
        return ToyState(gain=jnp.zeros(()), key=key, env_steps=jnp.zeros((), jnp.int32),
                        curve=jnp.full((config.n_evals,), jnp.nan), env_params=env_params, hparams=hp)

    def cycle(s):  # "learning": the gain grows by hp per cycle
        gain = s.gain + s.hparams
        return s.replace(gain=gain, env_steps=s.env_steps + config.cycle_steps), {"gain": gain}

    def act(gain, obs):
        return jnp.full((1,), gain)

    return loop.make_trainer(config, Line(), "toy", init=init, cycle=cycle, params_of=lambda s: s.gain, act=act)


def test_curve_is_the_evaluation_every_eval_every_steps():
    cfg = ToyConfig()
    trainer = _toy_trainer(cfg)
    out = jax.jit(trainer.train)(jax.random.key(0), jnp.float32(0.3), jnp.float32(0.5))
    assert (cfg.cycles_per_eval, cfg.n_cycles, cfg.n_evals) == (2, 6, 3)
    assert list(trainer.eval_steps) == [20, 40, 60] and trainer.noise is None
    # by hand: the key is split once per curve point; the gain after 2, 4, 6 cycles
    key, want = jax.random.key(0), []
    for i in range(cfg.n_evals):
        key, k_eval = jax.random.split(key)
        gain = 0.5 * cfg.cycles_per_eval * (i + 1)
        want.append(float(evaluate(Line(), lambda o, g=gain: jnp.full((1,), g), k_eval, 0.3, cfg.eval_episodes)))
    np.testing.assert_allclose(out.curve, want, rtol=1e-6)
    np.testing.assert_allclose(out.metrics["eval_return"], want, rtol=1e-6)
    np.testing.assert_array_equal(out.metrics["eval_step"], [20, 40, 60])
    np.testing.assert_allclose(out.metrics["gain"], 0.5 * np.arange(1, 7))  # per cycle
    assert float(out.params) == pytest.approx(3.0)


def test_chunks_compose_bit_for_bit_and_steps_past_the_end_are_not_recorded():
    cfg = ToyConfig()
    trainer = _toy_trainer(cfg)
    args = (jax.random.key(1), jnp.float32(-0.2), jnp.float32(0.25))
    out = jax.jit(trainer.train)(*args)
    chunk = jax.jit(trainer.train_chunk, static_argnums=1)
    s = trainer.init(*args)
    s, m1 = chunk(s, 2)
    assert np.isnan(np.asarray(s.curve[1:])).all() and int(s.env_steps) == 20
    s, m2 = chunk(s, 4)
    np.testing.assert_array_equal(s.curve, out.curve)
    np.testing.assert_array_equal(np.concatenate([m1["gain"], m2["gain"]]), out.metrics["gain"])
    past, m3 = chunk(s, 2)  # beyond total_steps: trained, evaluated, not recorded
    np.testing.assert_array_equal(past.curve, out.curve)
    assert int(past.env_steps) == 80 and m3["eval_step"].tolist() == [80]
    with pytest.raises(ValueError, match=r"n_cycles 3 must be a multiple of cycles_per_eval 2 \(eval_every 20 / "
                                         r"\(steps_per_cycle\) 10\)"):
        chunk(s, 3)
    with pytest.raises(ValueError, match="toy: n_cycles must be a positive int"):
        chunk(s, 0)


def test_schedule_checks():
    with pytest.raises(ValueError, match="toy: eval_every 25 must be a multiple of steps_per_cycle = 10"):
        ToyConfig(eval_every=25)
    with pytest.raises(ValueError, match="toy: total_steps 50 must be a multiple of eval_every 20"):
        ToyConfig(total_steps=50)


def test_preset_hparams_and_episode_metrics():
    hp = loop.preset_hparams("x", {"lr": 1e-3, "gamma": 0.99}, {"gamma": 0.9})
    assert hp["gamma"].dtype == jnp.float32 and float(hp["gamma"]) == pytest.approx(0.9)
    with pytest.raises(ValueError, match=r"x: unknown hyperparameter\(s\) \['lam'\]; valid: \['gamma', 'lr'\]"):
        loop.preset_hparams("x", {"lr": 1e-3, "gamma": 0.99}, {"lam": 0.9})
    with pytest.raises(ValueError, match=r"x: lr must be a scalar per lane .* shape \(2,\)"):
        loop.preset_hparams("x", {"lr": 1e-3}, {"lr": jnp.ones(2)})
    m = loop.episode_metrics(jnp.array([[0.0, 2.0], [4.0, 0.0]]), jnp.array([[False, True], [True, False]]), 7)
    assert (float(m["episode_return"]), int(m["episodes"]), m["env_steps"]) == (3.0, 2, 7)
    assert np.isnan(float(loop.episode_metrics(jnp.zeros(3), jnp.zeros(3, bool), 0)["episode_return"]))


def test_both_agents_are_built_on_the_loop():
    assert ddpg.Trainer is ppo.Trainer is loop.Trainer and ddpg.TrainOutput is ppo.TrainOutput is loop.TrainOutput
    d = ddpg.make_config("baselines", rollout_steps=10, num_envs=2, total_steps=80, eval_every=40)
    p = ppo.make_config("baselines", n_steps=8, num_envs=2, n_minibatches=2, total_steps=64, eval_every=32)
    assert (d.cycle_steps, d.cycles_per_eval, d.n_cycles, d.n_evals) == (20, 2, 4, 2)
    assert (p.cycle_steps, p.cycles_per_eval, p.n_cycles, p.n_evals) == (16, 2, 4, 2)


def test_varying_with_batches_a_scan_carry_at_once_and_changes_nothing():
    """``pytree.varying_with``: under vmap every array leaf (empty ones too) comes out batched with the
    key, so a scan from a reset's constants is batched in one pass (``envs.rollout``); the values
    are the same, and XLA folds the marks away."""
    from lepjax.pytree import varying_with

    tree = {"zero_vel": jnp.zeros(3), "empty": jnp.zeros((0, 2)), "alive": jnp.array(True), "n": 4}
    keys = jax.random.split(jax.random.key(0), 5)
    jax.vmap(lambda k: tree, out_axes=None)(keys)  # constants: unbatched under vmap ...
    for name in ("zero_vel", "empty", "alive"):
        with pytest.raises(ValueError):  # ... marked: batched
            jax.vmap(lambda k, name=name: varying_with(tree, k)[name], out_axes=None)(keys)
    out = jax.vmap(lambda k: varying_with(tree, k), out_axes={"zero_vel": 0, "empty": 0, "alive": 0, "n": None})(keys)
    assert out["n"] == 4 and out["empty"].shape == (5, 0, 2)
    np.testing.assert_array_equal(out["zero_vel"], np.zeros((5, 3)))
    assert bool(jnp.all(out["alive"]))
    hlo = jax.jit(lambda k, x: varying_with(x, k)).lower(keys[0], jnp.arange(3.0)).compile().as_text()
    assert " select(" not in hlo and " compare(" not in hlo, hlo
