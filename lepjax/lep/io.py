"""Saving and loading LEP models, versioned with the data they came from (SPEC.md section 5).

An LEP file is an .npz (written atomically, no pickle) holding every param leaf under its path
("norm/mean", "lstm/w_x", "head/w", ...) and one JSON string ``meta``::

    {"format": FORMAT, "config": LEPConfig fields, "data": data_summary (e.g. the training
     dataset's provenance, validation NLL), "run": lepjax.io.run_metadata (versions, git commit; no time: the file regenerates byte for byte)}

``load_lep(path, env=None)`` rebuilds the params against the config's shapes and, given an
environment, refuses a model whose observation or action size does not match it.
"""
import json
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.errors import UserError
from lepjax.io import load_npz, run_metadata, save_npz
from lepjax.lep.model import LEPConfig, check_params, init_model

FORMAT = "lepjax.lep.model/1"


class LEPModel(NamedTuple):
    """A loaded (or freshly trained) LEP: its params, config and metadata dict."""

    params: Any
    config: LEPConfig
    metadata: dict


def _key(path):
    return "/".join(str(getattr(k, "key", getattr(k, "idx", k))) for k in path)


def _env_name(env):
    return getattr(env, "name", type(env).__name__)


def check_compatible(model, env) -> None:
    """ValueError unless ``model`` (an LEPModel or LEPConfig) fits ``env``'s observation and action sizes."""
    config = model.config if isinstance(model, LEPModel) else model
    if not isinstance(config, LEPConfig):
        raise ValueError(f"check_compatible: needs an LEPModel or LEPConfig, got {type(model).__name__}")
    trained_on = ""
    if isinstance(model, LEPModel):
        envs = sorted({str(s.get("env")) for s in model.metadata.get("data", {}).get("sources", []) if "env" in s})
        trained_on = f" (data from {envs})" if envs else ""
    for what, mine, attr in (("action", config.act_size, "action_size"),
                             ("observation", config.obs_size, "observation_size")):
        theirs = getattr(env, attr, None)
        if theirs is None:
            raise ValueError(f"check_compatible: env {env!r} has no {attr} attribute")
        if int(theirs) != mine:
            raise ValueError(
                f"LEP model was trained for {what} size {mine}{trained_on} but env {_env_name(env)!r} has "
                f"{what} size {int(theirs)}"
            )


def save_lep(path, params, config: LEPConfig, data_summary: dict = None) -> None:
    """Write an LEP file (module docstring). ``data_summary``: JSON-able record of the training data and
    training (e.g. ``{**dataset.provenance, "training": train.summarize(history)}``)."""
    if not isinstance(config, LEPConfig):
        raise ValueError(f"save_lep: config must be an LEPConfig, got {type(config).__name__}")
    check_params(params, config)
    try:
        data = json.loads(json.dumps(data_summary or {}))
    except (TypeError, ValueError) as e:
        raise ValueError(f"save_lep: data_summary must be JSON-serialisable: {e}") from None
    meta = {"format": FORMAT, "config": config.to_dict(), "data": data, "run": run_metadata(config.to_dict(), with_time=False)}
    arrays = {f"p:{_key(p)}": np.asarray(x) for p, x in jax.tree_util.tree_flatten_with_path(params)[0]}
    save_npz(path, meta=np.asarray(json.dumps(meta)), **arrays)


def load_lep(path, env=None) -> LEPModel:
    """The LEPModel saved at ``path``; with ``env``, ``check_compatible`` is applied (ValueError)."""
    f = load_npz(path, "LEP file", "delete {path} and rerun the command that trained it (lepjax fit-lep)")
    if "meta" not in f:
        raise UserError(f"load_lep: {path} is not an LEP file (no meta)")
    meta = json.loads(str(f["meta"]))
    if meta.get("format") != FORMAT:
        raise UserError(f"load_lep: {path} has format {meta.get('format')!r}, expected {FORMAT!r}")
    config = LEPConfig.from_dict(meta["config"])
    template = jax.eval_shape(lambda: init_model(jax.random.key(0), config))
    leaves, flat = [], jax.tree_util.tree_flatten_with_path(template)[0]
    for p, ref in flat:
        name = f"p:{_key(p)}"
        if name not in f:
            raise UserError(f"load_lep: {path} lacks param {_key(p)!r} that config {config} needs")
        arr = f[name]
        if arr.shape != ref.shape:
            raise UserError(
                f"load_lep: param {_key(p)!r} of {path} has shape {arr.shape}, config wants {ref.shape}"
            )
        leaves.append(jnp.asarray(arr, ref.dtype))
    extra = sorted({k for k in f if k.startswith("p:")} - {f"p:{_key(p)}" for p, _ in flat})
    if extra:
        raise UserError(f"load_lep: {path} holds params {extra} the config does not know")
    params = jax.tree.unflatten(jax.tree.structure(template), leaves)
    model = LEPModel(params, config, meta)
    if env is not None:
        check_compatible(model, env)
    return model


__all__ = ["FORMAT", "LEPModel", "check_compatible", "save_lep", "load_lep"]
