"""Trajectory data for the learned exploration process (SPEC.md section 5; paper Sec. II-B).

A :class:`TrajectoryDataset` holds N trajectories of (state, action) pairs from policies that solved
earlier tasks (only trajectories are needed, not the policies):

  states  (N, T, obs) float32   s_t, the observation the action was chosen at
  actions (N, T, act) float32   a_t
  lengths (N,) int32            valid steps of each trajectory (steps >= length are padding)
  provenance                    JSON-able dict: {"count": N, "sources": [record, ...]}; one record per
                                origin (source e.g. "ppo:reach", env, count, seeds, git_commit, versions
                                and whatever the caller adds); ``concat`` concatenates the lists.

Training windows are random sub-sequences of length h (not whole episodes): ``random_windows``
draws start positions uniformly over all valid (trajectory, start) pairs, i.e. starts k with
k + h <= length. It is pure JAX and jittable (the LEP trainer calls the array form ``sample_windows``
inside ``lax.scan``). ``split`` separates train / held-out *by trajectory*, so no window of a held-out
trajectory is ever trained on.
"""
import dataclasses
import json


import jax
import jax.numpy as jnp
import numpy as np

from lepjax.errors import UserError
from lepjax.io import load_npz, run_metadata, save_npz
from lepjax.validation import positive_int

FORMAT = "lepjax.lep.dataset/1"


def _origin():
    """git commit and versions of the code that built a dataset (``lepjax.io.run_metadata``; no time, so
    that a regenerated dataset, and the LEP trained on it, are the same bytes)."""
    meta = run_metadata({}, with_time=False)
    return {k: meta[k] for k in ("git_commit", "lepjax", "jax")}


def _jsonable(d, who):
    try:
        return json.loads(json.dumps(d))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{who}: provenance must be JSON-serialisable: {e}") from None


@dataclasses.dataclass(frozen=True)
class TrajectoryDataset:
    """See the module docstring. Arrays are numpy; construction validates shapes."""

    states: np.ndarray
    actions: np.ndarray
    lengths: np.ndarray = None  # default: every trajectory uses all T steps
    provenance: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        s = np.asarray(self.states, np.float32)
        a = np.asarray(self.actions, np.float32)
        if s.ndim != 3 or a.ndim != 3 or s.shape[:2] != a.shape[:2]:
            raise ValueError(
                f"TrajectoryDataset: states must be (N, T, obs) and actions (N, T, act) with the same N, T; "
                f"got {s.shape} and {a.shape}"
            )
        n, t = s.shape[:2]
        ln = np.full((n,), t, np.int32) if self.lengths is None else np.asarray(self.lengths)
        if ln.shape != (n,) or not np.issubdtype(ln.dtype, np.integer) or np.any(ln < 0) or np.any(ln > t):
            raise ValueError(f"TrajectoryDataset: lengths must be (N,) = ({n},) ints in [0, {t}], got {ln!r}")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(a))):
            raise ValueError("TrajectoryDataset: states and actions must be finite")
        prov = _jsonable(dict(self.provenance), "TrajectoryDataset")
        prov.setdefault("sources", [])
        prov["count"] = int(n)
        object.__setattr__(self, "states", s)
        object.__setattr__(self, "actions", a)
        object.__setattr__(self, "lengths", ln.astype(np.int32))
        object.__setattr__(self, "provenance", prov)

    # ------------------------------------------------------------------ sizes
    @property
    def count(self) -> int:
        return int(self.states.shape[0])

    @property
    def horizon(self) -> int:
        """T, the padded trajectory length."""
        return int(self.states.shape[1])

    @property
    def obs_size(self) -> int:
        return int(self.states.shape[2])

    @property
    def act_size(self) -> int:
        return int(self.actions.shape[2])

    @property
    def mask(self) -> np.ndarray:
        """(N, T) bool, True on valid steps."""
        return np.arange(self.horizon)[None, :] < self.lengths[:, None]

    def num_windows(self, h: int) -> int:
        """Number of valid length-h windows (trajectory, start) pairs."""
        h = positive_int("windows", "h", h)
        return int(np.maximum(self.lengths - h + 1, 0).sum())

    def __repr__(self):
        srcs = [r.get("source", "?") for r in self.provenance.get("sources", [])]
        return (f"TrajectoryDataset(N={self.count}, T={self.horizon}, obs={self.obs_size}, act={self.act_size}, "
                f"sources={srcs})")

    # ------------------------------------------------------------------ io
    def save(self, path) -> None:
        """Write an .npz atomically: the arrays plus the provenance as a JSON string (no pickle)."""
        save_npz(path, states=self.states, actions=self.actions, lengths=self.lengths,
                 provenance=np.asarray(json.dumps(self.provenance)), format=np.asarray(FORMAT))

    @classmethod
    def load(cls, path) -> "TrajectoryDataset":
        f = load_npz(path, "trajectory dataset", "delete {path} and rerun to collect it again",
                     keys=("format", "states", "actions", "lengths", "provenance"))
        if str(f["format"]) != FORMAT:
            raise UserError(f"TrajectoryDataset.load: {path} is not a {FORMAT} file (format {str(f['format'])!r})")
        return cls(f["states"], f["actions"], f["lengths"], json.loads(str(f["provenance"])))

    # ------------------------------------------------------------------ building
    @classmethod
    def from_rollouts(cls, rollouts: dict, provenance: dict) -> "TrajectoryDataset":
        """From ``lepjax.envs.rollout`` output vmapped over N episodes: ``obs`` (N, T+1, obs), ``action``
        (N, T, act) and optionally ``alive`` (N, T). ``states = obs[:, :-1]`` (the obs each action was
        chosen at); a trajectory's length is its number of alive steps (the terminating step counts).
        ``provenance``: one source record (e.g. ``{"source": "ppo:reach", "env": "reach", "seeds": [...]}``);
        count, git commit and time are added."""
        obs = np.asarray(rollouts["obs"], np.float32)
        act = np.asarray(rollouts["action"], np.float32)
        if obs.ndim == 2:  # one episode
            obs, act = obs[None], act[None]
        if obs.ndim != 3 or act.ndim != 3 or obs.shape[0] != act.shape[0] or obs.shape[1] != act.shape[1] + 1:
            raise ValueError(
                "from_rollouts: need obs (N, T+1, obs) and action (N, T, act) (rollout output, vmapped); "
                f"got {obs.shape} and {act.shape}"
            )
        n, t = act.shape[:2]
        if "alive" in rollouts:
            alive = np.asarray(rollouts["alive"]).reshape(n, t).astype(bool)
            lengths = alive.sum(axis=1)
        else:
            lengths = np.full((n,), t)
        if not isinstance(provenance, dict):
            raise ValueError(f"from_rollouts: provenance must be a dict (one source record), got {provenance!r}")
        record = {**_jsonable(provenance, "from_rollouts"), "count": int(n), **_origin()}
        return cls(obs[:, :-1], act, lengths.astype(np.int32), {"sources": [record]})

    def subset(self, idx, note: dict = None) -> "TrajectoryDataset":
        """The trajectories ``idx`` (1-D int array); ``note`` is stored as provenance["subset"]."""
        idx = np.asarray(idx, np.int64)
        prov = dict(self.provenance)
        if note is not None:
            prov["subset"] = note
        return TrajectoryDataset(self.states[idx], self.actions[idx], self.lengths[idx], prov)

    def split(self, key, frac: float):
        """(train, held_out), splitting by trajectory: a random ``frac`` of the trajectories (rounded,
        at least 1, at most N-1) is held out. Each part's provenance["subset"] records the indices."""
        n = self.count
        if not (isinstance(frac, (int, float)) and 0.0 < float(frac) < 1.0):
            raise ValueError(f"split: frac (the held-out fraction) must lie in (0, 1), got {frac!r}")
        if n < 2:
            raise ValueError(f"split: needs at least 2 trajectories, got {n}")
        n_held = int(min(max(round(frac * n), 1), n - 1))
        perm = np.asarray(jax.random.permutation(key, n))
        held, train = np.sort(perm[:n_held]), np.sort(perm[n_held:])
        mk = lambda part, ix: {"part": part, "frac": float(frac), "of_count": n, "indices": ix.tolist()}  # noqa: E731
        return self.subset(train, mk("train", train)), self.subset(held, mk("held_out", held))

    def norm_stats(self) -> dict:
        """Mean and std (population) of the states over valid steps: {"mean": (obs,), "std": (obs,)}."""
        valid = self.states[self.mask]
        if valid.shape[0] == 0:
            raise ValueError("norm_stats: the dataset has no valid steps")
        return {"mean": valid.mean(0).astype(np.float32), "std": valid.std(0).astype(np.float32)}

    def jax_arrays(self):
        """(states, actions, lengths) as jax arrays, for ``sample_windows`` inside jit."""
        return jnp.asarray(self.states), jnp.asarray(self.actions), jnp.asarray(self.lengths)


def concat(datasets) -> TrajectoryDataset:
    """One dataset of all trajectories (padded to the longest T); provenance sources concatenated."""
    datasets = list(datasets)
    if not datasets:
        raise ValueError("concat: needs at least one dataset")
    obs, act = datasets[0].obs_size, datasets[0].act_size
    for d in datasets:
        if (d.obs_size, d.act_size) != (obs, act):
            raise ValueError(
                f"concat: all datasets need the same (obs, act) sizes; got {(obs, act)} and {(d.obs_size, d.act_size)}"
            )
    t = max(d.horizon for d in datasets)

    def pad(x):
        return np.pad(x, ((0, 0), (0, t - x.shape[1]), (0, 0)))

    sources = [r for d in datasets for r in d.provenance.get("sources", [])]
    return TrajectoryDataset(
        np.concatenate([pad(d.states) for d in datasets]), np.concatenate([pad(d.actions) for d in datasets]),
        np.concatenate([d.lengths for d in datasets]), {"sources": sources},
    )


def from_rollouts(rollouts, provenance) -> TrajectoryDataset:
    return TrajectoryDataset.from_rollouts(rollouts, provenance)


def load(path) -> TrajectoryDataset:
    return TrajectoryDataset.load(path)


def sample_windows(key, states, actions, lengths, h, n: int, length: int = None):
    """Array form of ``random_windows`` (jittable; n static): n windows of length h, start pairs
    (i, k) uniform over {k + h <= lengths[i]}. Returns (states (n,h,obs), actions (n,h,act), i (n,), k (n,)).
    ``length`` (static; default h, then static too): cut ``length`` >= h steps from each start instead,
    the first h of them the window (h may then be traced); the arrays must then hold ``length - h``
    steps after every trajectory's end (``pad_steps``), or a start near the end is moved.
    If no window is valid the result is garbage: check ``num_windows`` first (``random_windows`` does)."""
    length = h if length is None else length
    counts = jnp.maximum(lengths.astype(jnp.int32) - h + 1, 0)
    cum = jnp.cumsum(counts)
    u = jax.random.randint(key, (n,), 0, jnp.maximum(cum[-1], 1))
    i = jnp.searchsorted(cum, u, side="right")
    k = u - (cum[i] - counts[i])

    def cut(x, ii, kk):
        return jax.lax.dynamic_slice_in_dim(x[ii], kk, length, axis=0)

    s = jax.vmap(cut, (None, 0, 0))(states, i, k)
    a = jax.vmap(cut, (None, 0, 0))(actions, i, k)
    return s, a, i, k


_sample_windows_jit = jax.jit(sample_windows, static_argnums=(4, 5))


def pad_steps(x, steps: int):
    """``x`` (N, T, ...) with ``steps`` zero steps appended along T (for ``sample_windows(length=)``)."""
    return x if steps == 0 else jnp.pad(x, [(0, 0), (0, steps)] + [(0, 0)] * (x.ndim - 2))


def random_windows(key, dataset: TrajectoryDataset, h: int, n: int, *, return_index: bool = False):
    """n random length-h windows of ``dataset`` (see ``sample_windows``): (states (n,h,obs), actions
    (n,h,act)) as jax arrays, plus (traj index (n,), start (n,)) if ``return_index``."""
    h, n = positive_int("windows", "h", h), positive_int("windows", "n", n)
    if dataset.num_windows(h) == 0:
        raise ValueError(f"random_windows: no trajectory of {dataset!r} has {h} valid steps")
    s, a, i, k = _sample_windows_jit(key, *dataset.jax_arrays(), h, n)
    return (s, a, i, k) if return_index else (s, a)


__all__ = ["TrajectoryDataset", "concat", "from_rollouts", "load", "sample_windows", "random_windows", "pad_steps",
           "FORMAT"]
