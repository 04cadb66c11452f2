"""Shared test setup: persistent XLA compilation cache (MJX compiles are slow on CPU) and small helpers."""
import os
from pathlib import Path

os.environ.setdefault("LEPJAX_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))
# XLA:CPU's multi-threaded Eigen pool can wedge on vmapped programs: the suite once hung for good in
# a plain evaluation here (every thread parked on a futex in jax.Array._value), as reported in
# PyAutoLabs/PyAutoFit#1528/#1530 (2026-08), where this flag removed the hangs. Single-threaded Eigen
# only affects the tests' matmuls, which are tiny. Set before jax is imported. It did not remove the
# hang of batched LAPACK calls re-entering the pool (gdb: two workers in lapack_sgeqrf_ffi ->
# ParallelBatchMap); lepjax.linalg does (one matrix per LAPACK call under vmap).
_EIGEN = "--xla_cpu_multi_thread_eigen=false"
# The suite's time goes on compiling MJX programs for tiny runs. XLA's LLVM backend at optimisation
# level 0 compiles them in about half the time (lepjax.runtime.programs.CPU_FAST_COMPILE, measured there:
# 23 s instead of 41 s for the tiny PPO program) and runs them slower, which tiny runs do not feel;
# results agree with the default level to float rounding. Tests compare runs made under the same
# flags, never against numbers stored from another build.
_FAST = "--xla_backend_optimization_level=0"
for _flag in (_EIGEN, _FAST):
    if _flag.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _flag).strip()
# One CPU device, as the suite was written for, whatever lepjax._config.DEFAULT_HOST_DEVICES says: the
# 2 xdist workers already use both cores, and tests compare programs on one device; the sharding tests
# force 2 devices in their own subprocess, and tests/test_config.py checks the setting.
os.environ.setdefault("LEPJAX_HOST_DEVICES", "1")

import lepjax  # noqa: E402,F401  (applies XLA flags + cache before any jax use)
