"""Maximum-likelihood training of the LEP on random length-h windows (paper Sec. II-B; SPEC.md section 5).

Each gradient step draws ``batch_size`` windows uniformly over the valid (trajectory, start) pairs of
the training set (``dataset.sample_windows``, on device), and takes one Adam step (``lepjax.optim``,
gradient clipped by global norm) on the mean window NLL. Steps run in jitted chunks of ``eval_every``
under ``lax.scan``; after each chunk the NLL of a fixed set of held-out windows (drawn once from the
held-out trajectories) is recorded. No early stopping: the final params are returned together with the
whole validation curve. The input normaliser (mean/std of the training states) is fixed before
training and is not trained.

The learning rate is an argument of the jitted chunk (an array), so changing it does not recompile.
"""
import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.lep.dataset import TrajectoryDataset, random_windows, sample_windows
from lepjax.lep.model import LEPConfig, batch_nll, check_params, init_model
from lepjax.optim import adam, apply_updates, chain, clip_by_global_norm, global_norm
from lepjax.validation import positive_fields

TRAINABLE = ("lstm", "head")


@dataclasses.dataclass(frozen=True)
class LEPTrainConfig:
    """Training settings (ours; the paper gives none). lr: Adam step size; batch_size: windows per
    step; steps: gradient steps (a multiple of eval_every); grad_clip: global-norm clip;
    val_windows: held-out windows evaluated after every ``eval_every`` steps."""

    lr: float = 1e-3
    batch_size: int = 64
    steps: int = 5000
    grad_clip: float = 1.0
    eval_every: int = 250
    val_windows: int = 1024

    def __post_init__(self):
        positive_fields("LEPTrainConfig", self, ints=("batch_size", "steps", "eval_every", "val_windows"))
        if self.steps % self.eval_every:
            raise ValueError(f"LEPTrainConfig: steps {self.steps} must be a multiple of eval_every {self.eval_every}")
        positive_fields("LEPTrainConfig", self, floats=("lr", "grad_clip"))

    def to_dict(self):
        return dataclasses.asdict(self)


def _split(params):
    return {k: params[k] for k in TRAINABLE}, {k: v for k, v in params.items() if k not in TRAINABLE}


@functools.partial(jax.jit, static_argnames=("config", "tcfg", "n_steps"))
def _chunk(config: LEPConfig, tcfg: LEPTrainConfig, n_steps: int, train_p, fixed, opt_state, key, lr, data):
    states, actions, lengths = data
    opt = chain(clip_by_global_norm(tcfg.grad_clip), adam(lr))

    def loss(tp, s, a):
        return batch_nll(config, {**fixed, **tp}, s, a)

    def step(carry, k):
        tp, os_ = carry
        s, a, _, _ = sample_windows(k, states, actions, lengths, config.h, tcfg.batch_size)
        value, grads = jax.value_and_grad(loss)(tp, s, a)
        upd, os_ = opt.update(grads, os_, tp)
        return (apply_updates(tp, upd), os_), (value, global_norm(grads))

    (train_p, opt_state), (losses, gnorms) = jax.lax.scan(step, (train_p, opt_state), jax.random.split(key, n_steps))
    return train_p, opt_state, losses, gnorms


@functools.partial(jax.jit, static_argnames=("config",))
def _eval(config, params, states, actions):
    return batch_nll(config, params, states, actions)


def train_lep(key, config: LEPConfig, train_data: TrajectoryDataset, val_data: TrajectoryDataset = None,
              tcfg: LEPTrainConfig = LEPTrainConfig(), *, init_params=None, verbose: bool = False):
    """Train an LEP by maximum likelihood. Returns (params, history) with history a dict of numpy arrays:
    ``step`` (n_evals,), ``train_nll`` (mean training-batch NLL over each chunk), ``val_nll`` (held-out
    windows after each chunk; NaN without ``val_data``), ``grad_norm`` (chunk mean), ``seconds``; plus
    ``val_nll_init`` (before training) and ``norm`` (the normaliser used). NLLs in nats per action dim.

    init_params: continue from these params (their normaliser is kept); default ``init_model`` with
    the training states' mean/std."""
    if not isinstance(config, LEPConfig):
        raise ValueError(f"train_lep: config must be an LEPConfig, got {type(config).__name__}")
    for name, d in (("train_data", train_data), ("val_data", val_data)):
        if d is None and name == "val_data":
            continue
        if not isinstance(d, TrajectoryDataset):
            raise ValueError(f"train_lep: {name} must be a TrajectoryDataset, got {type(d).__name__}")
        if (d.obs_size, d.act_size) != (config.obs_size, config.act_size):
            raise ValueError(
                f"train_lep: {name} has (obs, act) sizes {(d.obs_size, d.act_size)}, the LEP config "
                f"{(config.obs_size, config.act_size)}"
            )
        if d.num_windows(config.h) == 0:
            raise ValueError(f"train_lep: {name} has no trajectory with h = {config.h} valid steps")
    k_init, k_val, k_train = jax.random.split(key, 3)
    if init_params is None:
        params = init_model(k_init, config, train_data.norm_stats())
    else:
        check_params(init_params, config)
        params = init_params
    train_p, fixed = _split(params)
    opt_state = chain(clip_by_global_norm(tcfg.grad_clip), adam(tcfg.lr)).init(train_p)
    data = train_data.jax_arrays()
    lr = jnp.asarray(tcfg.lr, jnp.float32)
    if val_data is not None:
        vs, va = random_windows(k_val, val_data, config.h, tcfg.val_windows)
        val = lambda p: float(_eval(config, p, vs, va))  # noqa: E731
    else:
        val = lambda p: float("nan")  # noqa: E731
    hist = {"step": [], "train_nll": [], "val_nll": [], "grad_norm": [], "seconds": []}
    val0 = val(params)
    t0 = time.perf_counter()
    n_chunks = tcfg.steps // tcfg.eval_every
    for i, k in enumerate(jax.random.split(k_train, n_chunks)):
        train_p, opt_state, losses, gnorms = _chunk(config, tcfg, tcfg.eval_every, train_p, fixed, opt_state, k, lr,
                                                    data)
        params = {**fixed, **train_p}
        hist["step"].append((i + 1) * tcfg.eval_every)
        hist["train_nll"].append(float(jnp.mean(losses)))
        hist["val_nll"].append(val(params))
        hist["grad_norm"].append(float(jnp.mean(gnorms)))
        hist["seconds"].append(time.perf_counter() - t0)
        if verbose:
            print(f"lep step {hist['step'][-1]}: train nll {hist['train_nll'][-1]:.4f} "
                  f"val nll {hist['val_nll'][-1]:.4f} ({hist['seconds'][-1]:.1f}s)")
    out = {k: np.asarray(v) for k, v in hist.items()}
    out["val_nll_init"] = val0
    out["norm"] = {k: np.asarray(v) for k, v in params["norm"].items()}
    if not np.all(np.isfinite(out["train_nll"])):
        raise FloatingPointError(f"train_lep: the training NLL became non-finite: {out['train_nll']}")
    return params, out


def summarize(history: dict) -> dict:
    """JSON-able summary of a history (for ``save_lep``'s data_summary / training record)."""
    return {"steps": int(history["step"][-1]), "final_train_nll": float(history["train_nll"][-1]),
            "final_val_nll": float(history["val_nll"][-1]), "val_nll_init": float(history["val_nll_init"]),
            "val_nll_curve": [float(v) for v in history["val_nll"]], "eval_steps": [int(s) for s in history["step"]]}


__all__ = ["LEPTrainConfig", "train_lep", "summarize", "TRAINABLE"]
