"""The agents train lanes of mixed KUKA tasks in ONE program on the multi-task env (``make("kuka")``):
a reach lane (300-step episodes) and a circle_force lane (500) side by side, with DDPG (Gaussian and
pink noise) and PPO. Tiny runs (CPU): finite losses, curves of the configured length, each lane's
episodes end at its own length, and no reward is counted after it."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lepjax.agents import ddpg, ppo
from lepjax.envs import episode_length_of, make
from lepjax.envs import kuka_constants as C
from lepjax.exploration import stack_params

ENV = make("kuka")
TASK_IDS = jnp.array([C.TASK_IDS["reach"], C.TASK_IDS["circle_force"]], jnp.int32)
PARAMS = jax.vmap(lambda i, k: ENV.sample_params(k, i))(TASK_IDS, jax.random.split(jax.random.key(7), 2))
KEYS = jax.random.split(jax.random.key(8), 2)
STEPS = 1000  # per lane: reach ends 3 episodes (300 steps each), circle_force 2 (500 each)
LENGTHS = np.asarray(episode_length_of(ENV, PARAMS))
pytestmark = pytest.mark.slow  # three agent compiles with MJX inside: about 6 min on 2 CPU cores


def _check(out, cfg, losses):
    assert out.curve.shape == (2, cfg.n_evals)
    assert np.all(np.isfinite(np.asarray(out.curve)))
    # a return counts at most one reward in [0, 1] per step of the lane's own episode
    assert np.all(np.asarray(out.curve) <= LENGTHS[:, None]) and np.all(np.asarray(out.curve) > 0)
    for name in losses:
        assert np.all(np.isfinite(np.asarray(out.metrics[name]))), name
    np.testing.assert_array_equal(np.asarray(out.metrics["episodes"]).sum(1), STEPS // LENGTHS)


@pytest.mark.parametrize("noise", ["gaussian", "pink"])
def test_ddpg_trains_mixed_task_lanes_in_one_program(noise):
    cfg = ddpg.make_config("baselines", exploration=noise, hidden=(16, 16), batch_size=16, replay_capacity=STEPS,
                           rollout_steps=100, train_steps=10, total_steps=STEPS, eval_every=STEPS // 2,
                           eval_episodes=1)
    trainer = ddpg.make_train(cfg, ENV)
    if noise == "pink":
        assert trainer.noise.init(jax.random.key(0), ddpg.make_hparams(cfg).noise).sequence.shape == (500, 7)
    hps = stack_params([ddpg.make_hparams(cfg, noise={"sigma": 0.2})] * 2)
    out = jax.jit(jax.vmap(trainer.train))(KEYS, PARAMS, hps)
    _check(out, cfg, ["critic_loss", "actor_loss"])


def test_ppo_trains_mixed_task_lanes_in_one_program():
    cfg = ppo.make_config("baselines", hidden=(16, 16), n_steps=100, n_minibatches=4, n_epochs=1,
                          total_steps=STEPS, eval_every=STEPS // 2, eval_episodes=1)
    trainer = ppo.make_train(cfg, ENV)
    hps = stack_params([ppo.make_hparams(cfg)] * 2)
    out = jax.jit(jax.vmap(trainer.train))(KEYS, PARAMS, hps)
    _check(out, cfg, ["pg_loss", "vf_loss"])
