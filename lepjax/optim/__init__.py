"""Optimisers as pure ``(init, update)`` pairs with explicit pytree state (optax-like, no optax)."""
from lepjax.optim.adam import ADAM_B1, ADAM_B2, ADAM_EPS, AdamState, adam
from lepjax.optim.base import GradientTransformation, apply_updates, chain, flatten, global_norm
from lepjax.optim.transforms import NO_DECAY_NAMES, add_l2, clip_by_global_norm, is_weight, linear_schedule

__all__ = [
    "ADAM_B1",
    "ADAM_B2",
    "ADAM_EPS",
    "AdamState",
    "GradientTransformation",
    "NO_DECAY_NAMES",
    "adam",
    "add_l2",
    "apply_updates",
    "chain",
    "clip_by_global_norm",
    "flatten",
    "global_norm",
    "is_weight",
    "linear_schedule",
]
