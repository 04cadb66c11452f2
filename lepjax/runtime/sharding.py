"""Lanes sharded over all visible devices, with JAX's own tools (``Mesh`` / ``NamedSharding`` / ``jit``).

A *lane* is one independent training run (seed x task instance x hyperparameter values); the
experiment code stacks lanes on a leading axis and runs ``jax.jit(jax.vmap(fn))``. This module runs
the same program with that axis split over a 1-D device mesh, so the experiment code does not change
with the device count::

    train = sharding.lane_parallel(trainer.train)              # mesh: all visible devices
    out = train(keys, env_params, hparams)                     # any lane count; out has the same lanes

Chunked training keeps its state padded and sharded between calls (no gathers, no copies: the state
is donated, its buffers reused in place)::

    init = sharding.lane_parallel(trainer.init, keep_padded=True)
    chunk = sharding.lane_parallel(trainer.train_chunk, static_argnums=1, donate_argnums=0, keep_padded=True)
    state = init(keys, env_params, hparams)                    # padded to a multiple of the device count
    for _ in range(k):
        state, metrics = chunk(state, n_cycles)                # metrics padded too
    state = sharding.unpad(state, n_lanes)

How it works:
  * ``lane_mesh(devices)``: ``Mesh(devices, ("lanes",))``; ``lane_sharding(mesh)``:
    ``NamedSharding(mesh, P("lanes"))``, every leaf's leading axis split over the devices (the other
    axes whole on each device). ``jax.vmap`` makes the lanes independent, so GSPMD partitions the
    program along the lane axis without communication; each device runs its block of lanes.
  * Padding: a lane count that the device count does not divide (``jax.Array`` shards must be even)
    is padded by ``pad_lanes`` with copies of lane 0 (valid inputs: the extra lanes compute lane 0
    again) and cut off again by ``unpad``. ``shard_lanes`` itself raises ValueError instead.
  * Unpadded outputs of a padded call (``keep_padded=False``) cannot be lane-sharded (uneven): they
    come back as the slice ``x[:n]`` of the sharded result, which JAX places replicated over the mesh.
    For large states use ``keep_padded=True`` and ``unpad`` once at the end.
  * One device: ``lane_parallel`` is exactly ``jax.jit(jax.vmap(fn))`` (no padding, no shardings;
    inputs put on that device).
  * One compilation per input shape (and value of the static arguments): the wrapper owns one
    ``jax.jit`` object and always hands it inputs with the same sharding.
  * Donation (``donate_argnums``): the donated arguments' buffers are reused for the outputs (the
    chunked state: in place, no second copy of the replay buffers). The caller must not use a donated
    argument again (rebind it: ``state, m = chunk(state, n)``); padded inputs are fresh copies, so
    there only the copies are consumed. Leaves that occur twice (the same array in two places of the
    donated arguments or also in a non-donated one: XLA would abort, "donate the same buffer twice")
    are copied first.

Results equal the one-device run bit for bit in ``tests/test_sharding.py`` (tiny DDPG, 3 lanes
padded to 4 over 2 CPU devices): the per-lane computation is the same and needs no communication.
XLA optimises the partitioned program separately, though, and its algebraic simplifier may rewrite
``a / sqrt(b)`` into ``a * rsqrt(b)`` (1 ulp apart) in one program and not the other; that is why
``normalize.normalize`` multiplies by an explicit ``jax.lax.rsqrt``. Should such a rewrite appear
elsewhere, differences start at ~1e-7 and, like any float difference, can grow over long runs.
"""
import resource
import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from lepjax.validation import integer, positive_int

AXIS = "lanes"


def lane_mesh(devices=None, axis_name: str = AXIS) -> Mesh:
    """A 1-D mesh over ``devices`` (default: all visible devices, ``jax.devices()``)."""
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("lane_mesh: no devices given")
    if len({d.id for d in devices}) != len(devices):
        raise ValueError(f"lane_mesh: devices repeat: {devices}")
    return Mesh(np.array(devices, dtype=object), (axis_name,))


def lane_sharding(mesh: Mesh) -> NamedSharding:
    """Leading (lane) axis split over the mesh's (only) axis, all other axes whole."""
    if len(mesh.axis_names) != 1:
        raise ValueError(f"lane_sharding: expected a 1-D mesh (lane_mesh), got axes {mesh.axis_names}")
    return NamedSharding(mesh, PartitionSpec(mesh.axis_names[0]))


def lane_count(tree, who: str = "lane_count") -> int:
    """The common leading dimension of every leaf of ``tree``; ValueError if leaves disagree, a leaf
    is a scalar, or there are no leaves."""
    leaves = jax.tree.leaves(tree)
    if not leaves:
        raise ValueError(f"{who}: the pytree has no array leaves (nothing to put on lanes)")
    counts = set()
    for leaf in leaves:
        shape = np.shape(leaf)
        if len(shape) == 0:
            raise ValueError(f"{who}: every leaf needs a leading lane axis, got a scalar leaf {leaf!r}")
        counts.add(shape[0])
    if len(counts) != 1:
        shapes = sorted({tuple(np.shape(x)) for x in leaves})
        raise ValueError(f"{who}: leaves disagree on the lane count (leading dims {sorted(counts)}; shapes {shapes})")
    return counts.pop()


def check_divisible(tree, n_devices: int, who: str = "shard_lanes") -> int:
    """The lane count of ``tree``; ValueError naming both counts unless ``n_devices`` divides it."""
    n_devices = positive_int(who, "n_devices", n_devices)
    n = lane_count(tree, who)
    if n % n_devices:
        raise ValueError(
            f"{who}: {n} lanes do not divide evenly over {n_devices} devices; "
            f"pad first (lepjax.sharding.pad_lanes(tree, {n_devices}) -> {n + (-n) % n_devices} lanes) "
            "or use lane_parallel, which pads and unpads"
        )
    return n


def pad_lanes(tree, n_devices: int):
    """``(padded, n_real)``: every leaf padded along the lane axis to the next multiple of
    ``n_devices`` with copies of lane 0 (unchanged if it divides already); ``unpad(out, n_real)``
    drops the extra lanes again. Works for typed PRNG key arrays too."""
    n_devices = positive_int("pad_lanes", "n_devices", n_devices)
    n = lane_count(tree, "pad_lanes")
    extra = (-n) % n_devices
    if extra == 0:
        return tree, n

    def pad(x):
        x = jnp.asarray(x)
        return jnp.concatenate([x, jnp.repeat(x[:1], extra, axis=0)], axis=0)

    return jax.tree.map(pad, tree), n


def unpad(tree, n_real: int):
    """The first ``n_real`` lanes of every leaf (undoes ``pad_lanes``)."""
    positive_int("unpad", "n_real", n_real)
    n = lane_count(tree, "unpad")
    if n_real > n:
        raise ValueError(f"unpad: n_real {n_real} exceeds the {n} lanes of the pytree")
    if n_real == n:
        return tree
    return jax.tree.map(lambda x: x[:n_real], tree)


def shard_lanes(tree, mesh: Mesh):
    """``tree`` with every leaf's leading (lane) axis sharded over ``mesh`` (``jax.device_put``: no
    copy for a leaf already sharded so). ValueError unless the device count divides the lane count
    (``pad_lanes`` first)."""
    check_divisible(tree, mesh.size, "shard_lanes")
    return jax.device_put(tree, lane_sharding(mesh))


def _as_tuple(argnums, who, name):
    if argnums is None:
        return ()
    nums = (argnums,) if isinstance(argnums, (int, np.integer)) else tuple(argnums)
    for i in nums:
        try:
            integer(who, name, i, low=0)
        except ValueError:
            raise ValueError(f"{who}: {name} must hold non-negative ints, got {argnums!r}") from None
    return tuple(sorted(set(int(i) for i in nums)))


def _buffers(x) -> tuple:
    """Identities of the device buffers behind a placed array (one per addressable shard)."""
    try:
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x = jax.random.key_data(x)  # a view of the same buffers
        return tuple(("buf", s.device.id, s.data.unsafe_buffer_pointer()) for s in x.addressable_shards)
    except Exception:  # not a jax.Array, or a backend without buffer pointers: fall back on identity
        return (("id", id(x)),)


class LaneParallel:
    """``jax.jit(jax.vmap(fn))`` with the lane axis sharded over ``mesh``; see ``lane_parallel``."""

    def __init__(self, fn, mesh=None, *, static_argnums=(), donate_argnums=(), keep_padded=False):
        if not callable(fn):
            raise ValueError(f"lane_parallel: fn must be callable, got {fn!r}")
        self.fn = fn
        self.mesh = lane_mesh() if mesh is None else mesh
        self.sharding = lane_sharding(self.mesh)
        self.static_argnums = _as_tuple(static_argnums, "lane_parallel", "static_argnums")
        self.donate_argnums = _as_tuple(donate_argnums, "lane_parallel", "donate_argnums")
        if set(self.static_argnums) & set(self.donate_argnums):
            raise ValueError("lane_parallel: an argument cannot be both static and donated")
        self.keep_padded = bool(keep_padded)
        static = self.static_argnums

        def batched(*args):
            dyn = [i for i in range(len(args)) if i not in static]

            def one(*lane_args):
                full = list(args)
                for i, a in zip(dyn, lane_args):
                    full[i] = a
                return fn(*full)

            return jax.vmap(one)(*[args[i] for i in dyn])

        batched.__name__ = getattr(fn, "__name__", "lanes")  # names the XLA program after fn
        kwargs = dict(static_argnums=static or None, donate_argnums=self.donate_argnums or None)
        if self.mesh.size > 1:
            kwargs["out_shardings"] = self.sharding  # a prefix: every output leaf lane-sharded
        self.jitted = jax.jit(batched, **kwargs)

    @property
    def n_devices(self) -> int:
        return self.mesh.size

    def _prepare(self, args):
        """(args padded, sharded and with donated leaves unaliased, n_real lanes)."""
        for i in self.static_argnums:
            if i >= len(args):
                raise ValueError(f"lane_parallel: static argument {i} missing ({len(args)} arguments given)")
        dyn = [i for i in range(len(args)) if i not in self.static_argnums]
        if not dyn:
            raise ValueError("lane_parallel: no lane (non-static) arguments given")
        lanes = [args[i] for i in dyn]
        padded, n_real = pad_lanes(lanes, self.n_devices)
        placed = shard_lanes(padded, self.mesh)
        args = list(args)
        for i, a in zip(dyn, placed):
            args[i] = a
        if self.donate_argnums:
            args = self._unalias(args)
        return args, n_real

    def _unalias(self, args):
        """Copy every donated leaf whose device buffers are already used by an earlier leaf (donated or
        not): ``device_put`` aliases buffers, so equal ids are not enough."""
        donated, static = self.donate_argnums, self.static_argnums
        seen = set()
        for i, a in enumerate(args):
            if i not in donated and i not in static:
                for x in jax.tree.leaves(a):
                    seen.update(_buffers(x))

        def fresh(x):
            bufs = _buffers(x)
            if seen.intersection(bufs):
                x = jax.device_put(x, x.sharding, may_alias=False)
                bufs = _buffers(x)
            seen.update(bufs)
            return x

        return [jax.tree.map(fresh, a) if i in donated else a for i, a in enumerate(args)]

    def __call__(self, *args):
        args, n_real = self._prepare(args)
        out = self.jitted(*args)
        return out if self.keep_padded else unpad(out, n_real)

    def lower(self, *args):
        """``jax.jit(...).lower`` on the prepared (padded, sharded) arguments: ``.compile()``,
        ``.as_text()``, ``.cost_analysis()``."""
        args, _ = self._prepare(args)
        return self.jitted.lower(*args)

    def cache_size(self) -> int:
        """Number of programs compiled so far (one per input shape / static-argument value)."""
        return self.jitted._cache_size()


def lane_parallel(fn, mesh=None, *, static_argnums=(), donate_argnums=(), keep_padded=False) -> LaneParallel:
    """``fn(*args)`` (one lane, pure, traceable, positional arguments) -> a function of stacked lanes: pads the lanes to a
    multiple of the device count (copies of lane 0), shards them over ``mesh`` (default: all visible
    devices), runs ``jax.jit(jax.vmap(fn))`` with lane-sharded outputs, and drops the padding again
    (``keep_padded=True`` returns the padded, still sharded outputs: chunked state across calls;
    ``unpad(out, n)`` at the end). ``static_argnums``: arguments passed to every lane as they are
    (hashable, e.g. ``train_chunk``'s ``n_cycles``); ``donate_argnums``: arguments whose buffers the
    outputs may reuse (the caller must not use them again). With one device: plain jit(vmap)."""
    return LaneParallel(fn, mesh, static_argnums=static_argnums, donate_argnums=donate_argnums,
                        keep_padded=keep_padded)


def _host_peak_rss_bytes():
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) * (1 if sys.platform == "darwin" else 1024)  # Linux reports KiB, macOS bytes


def device_summary(devices=None) -> dict:
    """Platform, device count and kinds, and memory: per device ``memory_stats()`` (bytes_in_use,
    peak_bytes_in_use, bytes_limit) where the backend reports them (GPU; None on CPU), and the host
    process' peak resident set size."""
    devices = list(jax.devices() if devices is None else devices)
    memory = []
    for d in devices:
        try:
            stats = d.memory_stats()
        except Exception:  # some backends raise instead of returning None
            stats = None
        memory.append(None if not stats else {k: int(stats[k]) for k in
                                              ("bytes_in_use", "peak_bytes_in_use", "bytes_limit") if k in stats})
    return {
        "platform": devices[0].platform if devices else jax.default_backend(),
        "device_count": len(devices),
        "process_count": jax.process_count(),
        "device_kinds": [d.device_kind for d in devices],
        "memory": memory,
        "host_peak_rss_bytes": _host_peak_rss_bytes(),
    }


def device_memory_limit(devices=None):
    """The smallest ``bytes_limit`` of the visible devices, or None where the backend reports none (CPU)."""
    limits = [m["bytes_limit"] for m in device_summary(devices)["memory"] if m and "bytes_limit" in m]
    return min(limits) if limits else None


def peak_memory(devices=None) -> dict:
    """The process' peak memory so far: ``device_peak_bytes`` (the largest ``peak_bytes_in_use`` of the
    visible devices; None where the backend reports none, as on CPU) and ``host_peak_rss_bytes``."""
    s = device_summary(devices)
    peaks = [m["peak_bytes_in_use"] for m in s["memory"] if m and "peak_bytes_in_use" in m]
    return {"device_peak_bytes": max(peaks) if peaks else None, "host_peak_rss_bytes": s["host_peak_rss_bytes"]}


__all__ = ["AXIS", "LaneParallel", "lane_mesh", "lane_sharding", "lane_count", "check_divisible", "pad_lanes",
           "unpad", "shard_lanes", "lane_parallel", "device_summary", "device_memory_limit", "peak_memory"]
