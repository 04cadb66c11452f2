"""Process-wide JAX settings lepjax relies on. Imported first by ``lepjax/__init__``.

* ``--xla_cpu_use_fusion_emitters=false``: on XLA:CPU the fusion emitters make vmapped ``mjx.step``
  100-700x slower and double compile time (SPEC.md section 8, measured again in BENCHMARKS.md).
  It only takes effect if set before jax creates its CPU backend, hence this module. jaxlib >= 0.11
  no longer knows the flag (it aborts on it: seen with jax 0.11.2 on the GPU machines), so it is only
  added for older jaxlib.
* float32 matmuls at full precision: RL is known to break under TF32 on GPUs (SPEC.md section 4).
* ``LEPJAX_CACHE_DIR`` (optional): a persistent compilation cache; tests and benchmarks set it, and
  the ``lepjax`` command uses ``DEFAULT_CLI_CACHE`` when it is unset.
"""
import os
from importlib import metadata


def _jaxlib_version() -> tuple:
    try:
        return tuple(int(p) for p in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0)


_CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
if _jaxlib_version() < (0, 11) and _CPU_FLAG.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _CPU_FLAG).strip()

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
