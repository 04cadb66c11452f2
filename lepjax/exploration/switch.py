"""One process per lane out of several: lanes of different noise families in one program.

``make_switch({"gaussian": g, "ou": o, "pink": p})`` is a :class:`NoiseProcess` whose params hold every
branch's params plus ``index`` (int32, which branch this lane uses). Each branch is called with the
same key, state and arguments it would get as the lane's only process, and the lane's noise is the
``index``-th branch's, so a lane behaves exactly as with that process alone (the other branches run
too, on their own state, and are discarded). On a GPU, where a step costs about the same for a few
or many lanes, one program of the families' lanes together costs about what one family's does.

  sw = make_switch({"gaussian": make_gaussian(7), "ou": make_ou(7)})
  p = sw.make_params(branch="ou", sigma=0.3)     # the "ou" lane, sigma 0.3; other branches at defaults
  eps, state = sw.sample(key, sw.init(key, p), obs, t, p)

Branches whose ``make_params`` needs arguments (an LEP needs its model) get them from ``defaults``:
``make_switch({"h10": lep10, "h25": lep25}, defaults={"h10": {"model": m10}, "h25": {"model": m25}})``.
"""
from typing import Any

import jax
import jax.numpy as jnp

from lepjax.exploration.base import NoiseProcess
from lepjax.pytree import pytree_dataclass

NAME = "switch"


class _RawObsSwitch(NoiseProcess):
    """A switch whose branches all take the raw environment observation (``obs_input``, as LEP's)."""

    __slots__ = ()
    obs_input = "raw"


@pytree_dataclass
class SwitchParams:
    """branches: tuple of each branch's params (in the switch's order); index: () int32, this lane's branch."""

    branches: Any
    index: jax.Array


def make_switch(processes: dict, defaults: dict = None) -> NoiseProcess:
    """The switch over ``processes`` ({name: NoiseProcess}, at least one, all of one action size).
    ``defaults``: {name: keyword arguments} of a branch's ``make_params`` wherever the switch builds
    that branch's params (the lane's own branch takes its overrides on top)."""
    if not isinstance(processes, dict) or not processes:
        raise ValueError(f"switch: processes must be a non-empty dict of name -> NoiseProcess, got {processes!r}")
    names = tuple(processes)
    procs = tuple(processes[n] for n in names)
    for n, p in zip(names, procs):
        if not isinstance(p, NoiseProcess):
            raise ValueError(f"switch: branch {n!r} is not a NoiseProcess, got {type(p).__name__}")
    sizes = {n: p.action_size for n, p in zip(names, procs)}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"switch: branches have different action sizes {sizes}")
    act = procs[0].action_size
    inputs = {n: getattr(p, "obs_input", "normalized") for n, p in zip(names, procs)}
    if len(set(inputs.values())) != 1:
        raise ValueError(f"switch: branches take different observations (obs_input) {inputs}")
    defaults = dict(defaults or {})
    if not set(defaults) <= set(names) or not all(isinstance(v, dict) for v in defaults.values()):
        raise ValueError(f"switch: defaults must map branch names {list(names)} to keyword dicts, got keys "
                         f"{sorted(defaults)}")

    def make_params(branch=names[0], **overrides) -> SwitchParams:
        """The lane of ``branch``, with ``overrides`` for that branch's ``make_params`` (keywords)."""
        if branch not in names:
            raise ValueError(f"switch: unknown branch {branch!r}; valid: {list(names)}")
        params = tuple(p.make_params(**{**defaults.get(n, {}), **(overrides if n == branch else {})})
                       for n, p in zip(names, procs))
        return SwitchParams(branches=params, index=jnp.asarray(names.index(branch), jnp.int32))

    def init(key, params: SwitchParams):
        return tuple(p.init(key, bp) for p, bp in zip(procs, params.branches))

    def reset(key, state, params: SwitchParams):
        return tuple(p.reset(key, s, bp) for p, s, bp in zip(procs, state, params.branches))

    def sample(key, state, obs, t, params: SwitchParams):
        outs = [p.sample(key, s, obs, t, bp) for p, s, bp in zip(procs, state, params.branches)]
        eps = jnp.stack([e for e, _ in outs])[params.index]
        return eps, tuple(s for _, s in outs)

    kind = _RawObsSwitch if inputs[names[0]] == "raw" else NoiseProcess
    return kind(f"{NAME}:" + "+".join(names), act, make_params, init, reset, sample)


def branch_names(process: NoiseProcess) -> tuple:
    """The branch names of a switch process, in index order."""
    if not process.name.startswith(f"{NAME}:"):
        raise ValueError(f"switch: {process.name!r} is not a switch process")
    return tuple(process.name[len(NAME) + 1:].split("+"))


__all__ = ["SwitchParams", "make_switch", "branch_names", "NAME"]
