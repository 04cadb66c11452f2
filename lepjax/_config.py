"""Process-wide JAX settings lepjax relies on. Imported first by ``lepjax/__init__``.

* ``--xla_cpu_use_fusion_emitters=false``: on XLA:CPU the fusion emitters make vmapped ``mjx.step``
  100-700x slower and double compile time (SPEC.md section 8, docs/design-notes.md).
  It only takes effect if set before jax creates its CPU backend, hence this module. jaxlib >= 0.11
  no longer knows the flag (it aborts on it: seen with jax 0.11.2 on the GPU machines), so it is only
  added for older jaxlib.
* float32 matmuls at full precision: RL is known to break under TF32 on GPUs (SPEC.md section 4).
* ``LEPJAX_CACHE_DIR`` (optional): a persistent compilation cache; tests and benchmarks set it, and
  the ``lepjax`` command uses ``DEFAULT_CLI_CACHE`` when it is unset.
* Host devices: ``LEPJAX_HOST_DEVICES=N`` asks XLA for N CPU devices
  (``--xla_force_host_platform_device_count``) and ``lepjax.runtime.sharding`` spreads the lanes over them;
  ``auto`` gives one per usable core. A count already in ``XLA_FLAGS`` wins; GPU runs are unaffected
  (the lanes go to the default backend's devices). The default is DEFAULT_HOST_DEVICES: the host's
  cores can be used through units trained side by side instead
  (``lepjax.experiments.campaign.default_parallel_units``), which keeps every result bit for bit and
  the compilation ahead; sharded lanes change the numbers (another vectorisation) and, on a busy CPU,
  stall in lockstep (docs/design-notes.md, "Lanes over CPU cores").
* mujoco-mjx prints "Failed to import warp: No module named 'warp'" (and the same for mujoco_warp)
  on import when the optional NVIDIA Warp backend is absent; lepjax does not use it, so exactly these
  two lines are dropped (any other output of that import, and any other warp failure, still shows).
"""
import contextlib
import importlib.abc
import importlib.util
import io
import os
import re
import sys
from importlib import metadata


def _jaxlib_version() -> tuple:
    try:
        return tuple(int(p) for p in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0)


_CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
if _jaxlib_version() < (0, 11) and _CPU_FLAG.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _CPU_FLAG).strip()

_HOST_FLAG = "--xla_force_host_platform_device_count"


DEFAULT_HOST_DEVICES = "1"  # see the module docstring: the cores go to units side by side instead


def usable_cores() -> int:
    """The cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` elsewhere)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, cores or 1)


def host_device_count(environ=os.environ) -> int:
    """CPU devices lepjax asks XLA for: ``LEPJAX_HOST_DEVICES`` (a positive int, or ``auto``: one per
    usable core), default DEFAULT_HOST_DEVICES. Any other value is reported on stderr in one line and
    1 is used."""
    text = (environ.get("LEPJAX_HOST_DEVICES", "").strip() or DEFAULT_HOST_DEVICES).lower()
    if text == "auto":
        return usable_cores()
    if text.isdigit() and int(text) >= 1:
        return int(text)
    sys.stderr.write(f"lepjax: LEPJAX_HOST_DEVICES={text!r} is not a positive int or 'auto'; using 1 CPU device\n")
    return 1


def xla_flags_with_host_devices(flags: str, n: int) -> str:
    """``flags`` (an XLA_FLAGS value) with ``--xla_force_host_platform_device_count=n`` added, unless
    it already names a count or ``n`` is 1 (jax's default)."""
    if _HOST_FLAG in flags or n == 1:
        return flags
    return (flags + f" {_HOST_FLAG}={n}").strip()


os.environ["XLA_FLAGS"] = xla_flags_with_host_devices(os.environ.get("XLA_FLAGS", ""), host_device_count())

# mujoco-mjx's two lines when the optional Warp package is absent (mujoco/mjx/warp/__init__.py).
WARP_ABSENT = re.compile(r"^Failed to import (warp|mujoco_warp): No module named 'warp'$")


class _QuietWarpImport(importlib.abc.MetaPathFinder):
    """Imports ``mujoco.mjx.warp`` with its stdout filtered through WARP_ABSENT (once, then gone)."""

    def find_spec(self, name, path=None, target=None):
        if name != "mujoco.mjx.warp":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            buf = io.StringIO()
            try:
                with contextlib.redirect_stdout(buf):
                    run(module)
            finally:
                kept = [ln for ln in buf.getvalue().splitlines(keepends=True) if not WARP_ABSENT.match(ln.rstrip("\n"))]
                sys.stdout.write("".join(kept))

        spec.loader.exec_module = exec_module
        return spec


if "mujoco.mjx.warp" not in sys.modules:
    sys.meta_path.insert(0, _QuietWarpImport())

import jax  # noqa: E402

jax.config.update("jax_default_matmul_precision", "highest")

# The command line's default cache folder when LEPJAX_CACHE_DIR is unset (ours: the XDG cache home).
DEFAULT_CLI_CACHE = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "lepjax", "xla")


def enable_cache(path) -> None:
    """Persistent compilation cache in ``path`` (every program compiled for >= 0.5 s)."""
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# Persistent-cache hits / misses of this process (jax.monitoring events), for benchmarks' compile times.
CACHE_EVENTS = {"hits": 0, "misses": 0}


def _count_cache_event(event, **_):
    if event == "/jax/compilation_cache/cache_hits":
        CACHE_EVENTS["hits"] += 1
    elif event == "/jax/compilation_cache/cache_misses":
        CACHE_EVENTS["misses"] += 1


jax.monitoring.register_event_listener(_count_cache_event)

if os.environ.get("LEPJAX_CACHE_DIR"):
    enable_cache(os.environ["LEPJAX_CACHE_DIR"])
