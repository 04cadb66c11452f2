"""Shared test setup: persistent XLA compilation cache (MJX compiles are slow on CPU) and small helpers."""
import os
from pathlib import Path

os.environ.setdefault("LEPJAX_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))
# XLA:CPU's multi-threaded Eigen pool can wedge on vmapped programs: the suite once hung for good in
# a plain evaluation here (every thread parked on a futex in jax.Array._value), as reported in
# PyAutoLabs/PyAutoFit#1528/#1530 (2026-08), where this flag removed the hangs. Single-threaded Eigen
# only affects the tests' matmuls, which are tiny. Set before jax is imported.
_EIGEN = "--xla_cpu_multi_thread_eigen=false"
if _EIGEN.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _EIGEN).strip()

import lepjax  # noqa: E402,F401  (applies XLA flags + cache before any jax use)
