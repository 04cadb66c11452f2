"""What each training lane of an experiment is: its figure, task, method, value, instance and seed.

A lane is one independent training run. ``figure_lanes(config)`` lists every lane the figures of a
``CampaignConfig`` compare, ``pipeline_lanes(config)`` the policies the continuous-learning pipeline
trains to make its LEPs. Lanes of any task and method can share a program (``lepjax.experiments.units``):
what a lane is does not depend on which program trains it.

Keys (common random numbers): every lane of one (figure, instance, seed) gets the same PRNG key,
whatever its method, so methods are compared on paired runs. A lane's key and its task instance fold
in the figure (or pipeline task) salt, the instance index and the seed index, so they do not depend on
how many instances, seeds or methods a config has: ``paper3``'s seed-0 lanes are ``paper``'s.
"""
from typing import NamedTuple

import jax
import numpy as np

from lepjax import envs
from lepjax.envs import kuka_constants as C
from lepjax.experiments import configs as K

FAMILIES = ("gaussian", "ou", "pink", "gsde", "param_noise")
"""DDPG exploration families of the figures besides LEP (``lepjax.exploration`` names)."""
PAPER_METHODS = ("gaussian", "ou", "lep", "ppo")
"""The paper's methods (Sec. V); the others are beyond the paper."""


class Lane(NamedTuple):
    """fig: "fig3" ... "fig6", or "pipe" for a pipeline policy; task: a KUKA task; method: a family of
    ``FAMILIES``, "lep" or "ppo"; value: sigma (families), h (lep), 0 (ppo); instance, seed: indices;
    agent: the DDPG / PPO preset ("baselines" or "lillicrap"); lep: the LEP it explores with ("lep1",
    "lep2", or "" for none)."""

    fig: str
    task: str
    method: str
    value: float
    instance: int
    seed: int
    agent: str = "baselines"
    lep: str = ""

    @property
    def is_pipeline(self) -> bool:
        return self.fig == "pipe"

    @property
    def group(self) -> str:
        """The figure-table group: ddpg_<family>, lep_h<h>, ppo, with a lillicrap_ prefix for that preset."""
        name = "ppo" if self.method == "ppo" else f"lep_h{int(self.value)}" if self.method == "lep" else f"ddpg_{self.method}"
        return name if self.agent == "baselines" else f"{self.agent}_{name}"

    def to_json(self) -> list:
        return [self.fig, self.task, self.method, float(self.value), int(self.instance), int(self.seed), self.agent,
                self.lep]


def from_json(rows) -> list:
    return [Lane(str(r[0]), str(r[1]), str(r[2]), float(r[3]), int(r[4]), int(r[5]), str(r[6]), str(r[7])) for r in rows]


def figure_lanes(config: K.CampaignConfig) -> list:
    """Every lane the figures of ``config`` compare, figure by figure, seed, method and value, instance."""
    out = []
    for fig in config.figures:
        task, lep = K.FIG_TASK[fig], K.FIG_LEP[fig]
        for s in range(config.seeds):
            for i in range(config.fig_instances(fig)):
                for fam in FAMILIES:
                    out += [Lane(fig, task, fam, v, i, s) for v in getattr(config, fam)]
                out += [Lane(fig, task, "lep", float(h), i, s, lep=lep) for h in config.lep_h]
                if config.ppo:
                    out.append(Lane(fig, task, "ppo", 0.0, i, s))
                if config.lillicrap:
                    out.append(Lane(fig, task, "ou", K.LILLICRAP_OU_SIGMA, i, s, agent="lillicrap"))
                    out.append(Lane(fig, task, "lep", float(config.pipe_lep_h), i, s, agent="lillicrap", lep=lep))
    return out


def needs_lep2(config: K.CampaignConfig) -> bool:
    return any(lane.lep == "lep2" for lane in figure_lanes(config))


def needs_lep1(config: K.CampaignConfig) -> bool:
    return needs_lep2(config) or any(lane.lep == "lep1" for lane in figure_lanes(config))


def pipeline_lanes(config: K.CampaignConfig) -> list:
    """The pipeline's policies: PPO on ``pipe_instances`` reach instances (LEP1's data), and DDPG + LEP1
    on as many force and circle instances (LEP2's data) where a figure needs LEP2."""
    out = []
    if needs_lep1(config):
        out += [Lane("pipe", "reach", "ppo", 0.0, i, 0) for i in range(config.pipe_instances)]
    if needs_lep2(config):
        for task in ("force", "circle"):
            out += [Lane("pipe", task, "lep", float(config.pipe_lep_h), i, 0, lep="lep1")
                    for i in range(config.pipe_instances)]
    return out


def steps_of(config: K.CampaignConfig, lane: Lane) -> int:
    return config.pipe_steps if lane.is_pipeline else config.total_steps


def _salt(lane: Lane) -> int:
    return K.PIPE_SALT[lane.task] if lane.is_pipeline else K.FIG_SALT[lane.fig]


def lane_keys(config: K.CampaignConfig, lanes) -> jax.Array:
    """(L,) PRNG keys: fold_in(fold_in(key(seed), salt), instance * 1000 + seed index)."""
    base = jax.random.key(config.seed)
    return jax.numpy.stack([jax.random.fold_in(jax.random.fold_in(base, _salt(ln)), ln.instance * 1000 + ln.seed)
                            for ln in lanes])


def instance_params(config: K.CampaignConfig, lanes) -> envs.TaskParams:
    """The task instance of every lane (stacked, (L, ...)), drawn from its task's sampler with the key
    fold_in(fold_in(key(instance_seed), salt), instance) and validated."""
    by_task = {}
    for j, ln in enumerate(lanes):
        by_task.setdefault(ln.task, []).append(j)
    parts, order = [], []
    for task, idx in by_task.items():
        env = envs.make(task)
        keys = jax.numpy.stack([
            jax.random.fold_in(jax.random.fold_in(jax.random.key(
                config.pipe_instance_seed if lanes[j].is_pipeline else config.instance_seed), _salt(lanes[j])),
                lanes[j].instance) for j in idx])
        p = jax.vmap(env.sample_params)(keys)
        env.validate_params(p)
        parts.append(p)
        order += idx
    stacked = jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *parts)
    inverse = np.argsort(np.asarray(order))
    return jax.tree.map(lambda x: jax.numpy.asarray(x[inverse]), stacked)


def episode_lengths(lanes) -> np.ndarray:
    """(L,) each lane's episode length in control steps (its task's)."""
    return np.asarray([C.EPISODE_STEPS[ln.task] for ln in lanes], np.int64)


__all__ = ["Lane", "FAMILIES", "PAPER_METHODS", "figure_lanes", "pipeline_lanes", "needs_lep1", "needs_lep2",
           "lane_keys", "instance_params", "episode_lengths", "steps_of", "from_json"]
