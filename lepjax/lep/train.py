"""Maximum-likelihood training of the LEP on random length-h windows (paper Sec. II-B; SPEC.md section 5).

Each gradient step draws ``batch_size`` windows uniformly over the valid (trajectory, start) pairs of
the training set (``dataset.sample_windows``, on device), and takes one Adam step (``lepjax.optim``,
gradient clipped by global norm) on the mean window NLL. Steps run in jitted chunks of ``eval_every``
under ``lax.scan``; after each chunk the NLL of a fixed set of held-out windows (drawn once from the
held-out trajectories) is recorded. No early stopping: the final params are returned together with the
whole validation curve. The input normaliser (mean/std of the training states) is fixed before
training and is not trained.

The learning rate is an argument of the jitted chunk (an array), so changing it does not recompile.
``train_leps`` trains LEPs that differ only in h as lanes of one such program (``vmap``): each lane's
windows are cut as long as the longest h and its loss masked past its own h, so lane j trains what
``train_lep`` trains alone, up to float rounding; ``train_lep`` is its one-lane case.
"""
import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.lep.dataset import TrajectoryDataset, pad_steps, sample_windows
from lepjax.lep.model import LEPConfig, batch_nll, check_params, init_model
from lepjax.optim import adam, apply_updates, chain, clip_by_global_norm, flatten, global_norm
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


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _lane(tree, j):
    return jax.tree.map(lambda x: x[j], tree)


def _over_lanes(f, n_lanes: int):
    """``jax.vmap(f)`` over a leading lane axis; one lane is run without it (XLA:CPU runs a
    size-1 vmapped LSTM step ~20 % slower, and the numbers stay the unbatched program's)."""
    if n_lanes > 1:
        return jax.vmap(f)
    return lambda *args: jax.tree.map(lambda x: x[None], f(*_lane(args, 0)))


def _window_mask(length: int, h, masked: bool):
    """(length,) True on a window's first h steps; None when every lane's windows are ``length`` long."""
    return jnp.arange(length) < h if masked else None


@functools.partial(jax.jit, static_argnames=("config", "tcfg", "n_steps", "masked"))
def _chunk(config: LEPConfig, tcfg: LEPTrainConfig, n_steps: int, masked: bool, train_p, fixed, opt_state, keys,
           hs, lr, data):
    """``n_steps`` Adam steps of every lane at once. train_p, fixed, opt_state: stacked over the lanes;
    keys (lanes,): the chunk's key of each lane; hs (lanes,) int32: each lane's window length h (the
    windows are cut ``config.h`` long, the longest h, and masked past h). Returns the updated
    (train_p, opt_state) and the losses and gradient norms, (n_steps, lanes) each."""
    states, actions, lengths = data
    opt = chain(clip_by_global_norm(tcfg.grad_clip), flatten(adam(lr)))

    def lane_step(tp, os_, fx, k, h):
        s, a, _, _ = sample_windows(k, states, actions, lengths, h, tcfg.batch_size, length=config.h)
        mask = _window_mask(config.h, h, masked)
        value, grads = jax.value_and_grad(lambda p: batch_nll(config, {**fx, **p}, s, a, mask))(tp)
        upd, os_ = opt.update(grads, os_, tp)
        return apply_updates(tp, upd), os_, value, global_norm(grads)

    def step(carry, k):
        tp, os_ = carry
        tp, os_, value, gnorm = _over_lanes(lane_step, hs.shape[0])(tp, os_, fixed, k, hs)
        return (tp, os_), (value, gnorm)

    step_keys = jnp.swapaxes(_over_lanes(lambda k: jax.random.split(k, n_steps), hs.shape[0])(keys), 0, 1)
    (train_p, opt_state), (losses, gnorms) = jax.lax.scan(step, (train_p, opt_state), step_keys)
    return train_p, opt_state, losses, gnorms


@functools.partial(jax.jit, static_argnames=("config", "n"))
def _val_windows(config: LEPConfig, n: int, keys, hs, data):
    """Each lane's ``n`` held-out windows, cut ``config.h`` long: (lanes, n, config.h, obs / act)."""
    def one(k, h):
        s, a, _, _ = sample_windows(k, *data, h, n, length=config.h)
        return s, a
    return _over_lanes(one, hs.shape[0])(keys, hs)


@functools.partial(jax.jit, static_argnames=("config", "masked"))
def _eval(config, masked, params, hs, states, actions):
    """(lanes,) held-out NLL of each lane's params on its windows."""
    return _over_lanes(lambda p, h, s, a: batch_nll(config, p, s, a, _window_mask(config.h, h, masked)),
                       hs.shape[0])(params, hs, states, actions)


def _check(configs, train_data, val_data):
    """The LEP config all lanes share, with h set to the longest of theirs (the windows' cut)."""
    if not configs or not all(isinstance(c, LEPConfig) for c in configs):
        raise ValueError(f"train_leps: configs must be a non-empty list of LEPConfig, got {configs!r}")
    others = {dataclasses.replace(c, h=1) for c in configs}
    if len(others) > 1:
        raise ValueError(f"train_leps: the LEPs trained together may differ in h only, got {configs}")
    for name, d in (("train_data", train_data), ("val_data", val_data)):
        if d is None and name == "val_data":
            continue
        if not isinstance(d, TrajectoryDataset):
            raise ValueError(f"train_lep: {name} must be a TrajectoryDataset, got {type(d).__name__}")
        c = configs[0]
        if (d.obs_size, d.act_size) != (c.obs_size, c.act_size):
            raise ValueError(
                f"train_lep: {name} has (obs, act) sizes {(d.obs_size, d.act_size)}, the LEP config "
                f"{(c.obs_size, c.act_size)}"
            )
        for h in sorted({c.h for c in configs}):
            if d.num_windows(h) == 0:
                raise ValueError(f"train_lep: {name} has no trajectory with h = {h} valid steps")
    return dataclasses.replace(configs[0], h=max(c.h for c in configs))


def train_leps(keys, configs, train_data: TrajectoryDataset, val_data: TrajectoryDataset = None,
               tcfg: LEPTrainConfig = LEPTrainConfig(), *, init_params=None, verbose: bool = False):
    """Train LEPs that differ only in their window length h, as lanes of one program (a GPU runs the
    lanes in the time of the longest h alone: the steps are latency-bound). Lane j is what
    ``train_lep(keys[j], configs[j], ...)`` trains, up to float rounding: the same initial params,
    training windows and held-out windows, shorter windows cut as long as the longest and masked
    past their h. Returns [(params, history)] in the order of ``configs``; each history's
    ``seconds`` is the whole program's. ``init_params``: one params pytree per lane, or None."""
    base = _check(configs, train_data, val_data)
    if len(keys) != len(configs):
        raise ValueError(f"train_leps: {len(keys)} keys for {len(configs)} configs (one key per LEP)")
    masked = any(c.h != base.h for c in configs)
    pad = base.h - min(c.h for c in configs)  # steps after a trajectory's end a longest-h cut may read
    hs = jnp.asarray([c.h for c in configs], jnp.int32)
    lane_keys = [jax.random.split(k, 3) for k in keys]  # (init, held-out windows, training) per lane
    if init_params is None:
        norm = train_data.norm_stats()
        params = [init_model(k[0], c, norm) for k, c in zip(lane_keys, configs)]
    else:
        if len(init_params) != len(configs):
            raise ValueError(f"train_leps: {len(init_params)} init_params for {len(configs)} configs")
        for p, c in zip(init_params, configs):
            check_params(p, c)
        params = list(init_params)
    params = _stack(params)
    train_p, fixed = _split(params)
    opt_state = _over_lanes(chain(clip_by_global_norm(tcfg.grad_clip), flatten(adam(tcfg.lr))).init, len(configs))(train_p)
    states, actions, lengths = train_data.jax_arrays()
    data = (pad_steps(states, pad), pad_steps(actions, pad), lengths)
    lr = jnp.asarray(tcfg.lr, jnp.float32)
    n_lanes = len(configs)
    if val_data is not None:
        v_states, v_actions, v_lengths = val_data.jax_arrays()
        vdata = (pad_steps(v_states, pad), pad_steps(v_actions, pad), v_lengths)
        vs, va = _val_windows(base, tcfg.val_windows, jnp.stack([k[1] for k in lane_keys]), hs, vdata)
        val = lambda p: np.asarray(_eval(base, masked, p, hs, vs, va), np.float64)  # noqa: E731
    else:
        val = lambda p: np.full(n_lanes, np.nan)  # noqa: E731
    hist = {"step": [], "train_nll": [], "val_nll": [], "grad_norm": [], "seconds": []}
    val0 = val(params)
    t0 = time.perf_counter()
    n_chunks = tcfg.steps // tcfg.eval_every
    chunk_keys = jnp.stack([jax.random.split(k[2], n_chunks) for k in lane_keys], axis=1)  # (chunks, lanes)
    for i in range(n_chunks):
        train_p, opt_state, losses, gnorms = _chunk(base, tcfg, tcfg.eval_every, masked, train_p, fixed, opt_state,
                                                    chunk_keys[i], hs, lr, data)
        params = {**fixed, **train_p}
        hist["step"].append((i + 1) * tcfg.eval_every)
        hist["train_nll"].append(np.asarray(jnp.mean(losses, axis=0)))
        hist["val_nll"].append(val(params))
        hist["grad_norm"].append(np.asarray(jnp.mean(gnorms, axis=0)))
        hist["seconds"].append(time.perf_counter() - t0)
        if verbose:
            nlls = lambda v: " ".join(f"{x:.4f}" for x in v)  # noqa: E731  (one per lane)
            lanes = f" (h {' '.join(str(c.h) for c in configs)})" if n_lanes > 1 else ""
            print(f"lep step {hist['step'][-1]}{lanes}: train nll {nlls(hist['train_nll'][-1])} "
                  f"val nll {nlls(hist['val_nll'][-1])} ({hist['seconds'][-1]:.1f}s)")
    out = []
    for j in range(n_lanes):
        h_j = {k: (np.asarray(v) if k in ("step", "seconds") else np.asarray([x[j] for x in v]))
               for k, v in hist.items()}
        p_j = _lane(params, j)
        h_j["val_nll_init"] = float(val0[j])
        h_j["norm"] = {k: np.asarray(v) for k, v in p_j["norm"].items()}
        if not np.all(np.isfinite(h_j["train_nll"])):
            raise FloatingPointError(f"train_lep: the training NLL of h = {configs[j].h} became non-finite: "
                                     f"{h_j['train_nll']}")
        out.append((p_j, h_j))
    return out


def train_lep(key, config: LEPConfig, train_data: TrajectoryDataset, val_data: TrajectoryDataset = None,
              tcfg: LEPTrainConfig = LEPTrainConfig(), *, init_params=None, verbose: bool = False):
    """Train an LEP by maximum likelihood. Returns (params, history) with history a dict of numpy arrays:
    ``step`` (n_evals,), ``train_nll`` (mean training-batch NLL over each chunk), ``val_nll`` (held-out
    windows after each chunk; NaN without ``val_data``), ``grad_norm`` (chunk mean), ``seconds``; plus
    ``val_nll_init`` (before training) and ``norm`` (the normaliser used). NLLs in nats per action dim.

    init_params: continue from these params (their normaliser is kept); default ``init_model`` with
    the training states' mean/std. (``train_leps`` with one lane.)"""
    if not isinstance(config, LEPConfig):
        raise ValueError(f"train_lep: config must be an LEPConfig, got {type(config).__name__}")
    return train_leps([key], [config], train_data, val_data, tcfg, verbose=verbose,
                      init_params=None if init_params is None else [init_params])[0]


def summarize(history: dict) -> dict:
    """JSON-able summary of a history (for ``save_lep``'s data_summary / training record)."""
    return {"steps": int(history["step"][-1]), "final_train_nll": float(history["train_nll"][-1]),
            "final_val_nll": float(history["val_nll"][-1]), "val_nll_init": float(history["val_nll_init"]),
            "val_nll_curve": [float(v) for v in history["val_nll"]], "eval_steps": [int(s) for s in history["step"]]}


__all__ = ["LEPTrainConfig", "train_lep", "train_leps", "summarize", "TRAINABLE"]
