"""Environments: the KUKA LWR 4+ tasks (MJX) and the point-mass world, gymnax-style.

``make(name)`` for "reach", "force", "circle", "circle_force" and "pointmass". See
``lepjax.envs.base`` for the protocol agents rely on.
"""
from lepjax.envs.base import Environment
from lepjax.envs.kuka import KukaEnv, KukaState
from lepjax.envs.pointmass import PointMassEnv, PointMassParams, pointmass_expert
from lepjax.envs.rollout import rollout
from lepjax.envs.success import THRESHOLDS, physical_success, threshold
from lepjax.envs.tasks import TaskParams
from lepjax.envs.wrappers import AutoReset

ENV_NAMES = ("reach", "force", "circle", "circle_force", "pointmass")
_CACHE = {}


def make(name: str):
    """The environment called ``name`` (one shared instance per name: models are compiled once)."""
    if name not in ENV_NAMES:
        raise ValueError(f"unknown environment {name!r}; expected one of {ENV_NAMES}")
    if name not in _CACHE:
        _CACHE[name] = PointMassEnv() if name == "pointmass" else KukaEnv(name)
    return _CACHE[name]


__all__ = ["make", "ENV_NAMES", "Environment", "KukaEnv", "KukaState", "TaskParams", "PointMassEnv",
           "PointMassParams", "pointmass_expert", "rollout", "AutoReset", "THRESHOLDS", "threshold",
           "physical_success"]
