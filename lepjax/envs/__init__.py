"""Environments: the KUKA LWR 4+ tasks (MJX) and the point-mass world, gymnax-style.

``make(name)`` for "reach", "force", "circle", "circle_force", "kuka" (all four KUKA tasks in one
env: the task is part of the instance, ``TaskParams.task_id``) and "pointmass". See
``lepjax.envs.base`` for the protocol agents rely on.
"""
import jax.numpy as jnp

from lepjax.envs.base import Environment
from lepjax.envs.kuka import KukaEnv, KukaState
from lepjax.envs.pointmass import PointMassEnv, PointMassParams, pointmass_expert
from lepjax.envs.rollout import rollout
from lepjax.envs.success import THRESHOLDS, physical_criteria, physical_success, threshold
from lepjax.envs.tasks import TaskParams
from lepjax.envs.tasks import sample_params as sample_task_params
from lepjax.envs.wrappers import AutoReset

ENV_NAMES = ("reach", "force", "circle", "circle_force", "kuka", "pointmass")
_CACHE = {}


def make(name: str):
    """The environment called ``name`` (one shared instance per name: models are compiled once)."""
    if name not in ENV_NAMES:
        raise ValueError(f"unknown environment {name!r}; expected one of {ENV_NAMES}")
    if name not in _CACHE:
        _CACHE[name] = PointMassEnv() if name == "pointmass" else KukaEnv(None if name == "kuka" else name)
    return _CACHE[name]


def episode_length_of(env, params):
    """The episode length [control steps] of each instance in ``params`` (int32, the batch shape of
    ``params``; a scalar ``env.episode_length`` for envs whose instances all share it). Normalised
    return = return / this, per lane; in the multi-task env reach / force lanes have 300, circle 500."""
    own = getattr(env, "episode_length_of", None)
    return own(params) if own is not None else jnp.asarray(env.episode_length, jnp.int32)


__all__ = ["make", "ENV_NAMES", "episode_length_of", "sample_task_params", "Environment", "KukaEnv", "KukaState",
           "TaskParams", "PointMassEnv", "PointMassParams", "pointmass_expert", "rollout", "AutoReset",
           "THRESHOLDS", "threshold", "physical_success", "physical_criteria"]
