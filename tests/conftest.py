"""Shared test setup: persistent XLA compilation cache (MJX compiles are slow on CPU) and small helpers."""
import os
from pathlib import Path

os.environ.setdefault("LEPJAX_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))

import lepjax  # noqa: E402,F401  (applies XLA flags + cache before any jax use)
