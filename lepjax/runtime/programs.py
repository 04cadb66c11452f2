"""Compiled programs cached by key in this process, compiled ahead of their use in background threads.

  progs = programs.Registry()
  progs.precompile([(key, lambda: jitted.lower(*args))])   # returns at once; traced and compiled behind
  compiled = progs.get(key, lambda: jitted.lower(*args))    # ready, pending (waits), or compiled now
  out = compiled(*args)

Tracing holds the GIL, so one thread per ``precompile`` traces its programs in order while
``COMPILE_WORKERS`` threads, shared by all of them, compile them first come first served (XLA compiles
one program on about one core, so more at once only slow the first ones down). A failed background compilation
is retried by ``get`` in the caller's thread, where its error then surfaces. ``compiler_options``
(``compiler_options(backend)``: ``CPU_FAST_COMPILE``, ``GPU_COMPILER_OPTIONS``) are passed to every compilation. On the persistent compilation cache
(``lepjax._config.enable_cache``) a program compiled in an earlier process loads in seconds.
"""
import concurrent.futures
import os
import threading
import time

COMPILE_WORKERS = 2
"""Threads compiling ahead (ours): two keep both cores of a laptop-class CPU busy while a third traces
(docs/design-notes.md, "Compiling ahead")."""
CPU_FAST_COMPILE = {"xla_backend_optimization_level": 0}
"""XLA:CPU options for test-size runs (ours). Measured on this repo's 2-core CPU: the tiny PPO
program compiled in 23 s instead of 41 s; its run got slower (0.58 s against 0.24 s); curves agreed
to ~1e-6."""
GPU_COMPILER_OPTIONS = {"xla_gpu_autotune_level": 0, "xla_gpu_enable_triton_gemm": False}
"""XLA:GPU options for every training program (ours; BENCHMARKS.md "XLA:GPU options"). GEMM autotuning
off: a paper DDPG unit's cold compile took about 6 min with it, 1 min without, at the same chunk time
(H100 / H200, 2026-12-21). Triton GEMMs off, so cuBLAS runs them with its heuristics (untuned Triton
tiles are slow): the ``lillicrap`` preset's 400-300 DDPG train chunk 64.6 -> 38.6 s, a 64-64 one 22.5
-> 20.8 s (H100, 2026-12-22, experiments/results/gpu/gemm_flags_h100_2026-12-22)."""


def compiler_options(backend: str, cpu_fast: bool = False, xla_flags: str = None):
    """The options a training program compiles with on ``backend`` ("cpu", "gpu", ...): on a CPU
    ``CPU_FAST_COMPILE`` if ``cpu_fast``; on a GPU ``GPU_COMPILER_OPTIONS``, less each option that
    ``xla_flags`` (default: the ``XLA_FLAGS`` environment variable) sets, so a user's flag wins; else
    none (None)."""
    if backend == "cpu":
        return dict(CPU_FAST_COMPILE) if cpu_fast else None
    if backend not in ("gpu", "cuda", "rocm"):
        return None
    flags = os.environ.get("XLA_FLAGS", "") if xla_flags is None else xla_flags
    given = {f.lstrip("-").split("=", 1)[0] for f in flags.split()}
    return {k: v for k, v in GPU_COMPILER_OPTIONS.items() if k not in given} or None


class Registry:
    """key -> compiled program (or a Future while it compiles in the background)."""

    def __init__(self, compiler_options=None, workers: int = COMPILE_WORKERS, progress=None, serial: bool = False):
        self.options = dict(compiler_options or {})
        self.progress = progress  # a lepjax.runtime.progress.Progress, or None (silent)
        self.workers = 1 if serial else workers
        # serial: one program at a time, traced and compiled in the order asked. Measured on this repo's
        # 2-core CPU (BENCHMARKS.md "The main command"): XLA:CPU compiles a program on about 1.2 cores and
        # tracing holds the GIL, so two programs compiled together both finish late (the quick PPO and
        # DDPG + LEP train chunks: 94 and 85 s alone, 177 s for both together); one by one, the first
        # one needed is ready in about half the time.
        self.serial = serial
        self._queued = 0  # serial: programs waiting for the worker
        self._programs = {}
        self._lock = threading.RLock()  # (a Future's callbacks run where it is set, under this lock)
        self._urgent = threading.Condition(self._lock)  # notified when an urgent program is ready
        self._n_urgent = 0  # programs precompiled not ``ahead`` and not compiled yet
        self._pool = None  # the background compilers: ``workers`` threads shared by every precompile
        self._cancelled = threading.Event()
        self.compile_s = {}  # key -> seconds its compilation took (tracing + XLA), wherever it ran

    def _compile(self, key, lowered_or_lower):
        t0 = time.perf_counter()
        lowered = lowered_or_lower() if callable(lowered_or_lower) else lowered_or_lower
        out = lowered.compile(compiler_options=self.options or None)
        self.compile_s[key] = self.compile_s.get(key, 0.0) + time.perf_counter() - t0
        return out

    def get(self, key, lower):
        """The compiled program ``key``: cached, from its background compilation, or ``lower()``
        compiled now."""
        with self._lock:
            value = self._programs.get(key)
        if isinstance(value, concurrent.futures.Future):
            while not value.done():  # wakes up for Ctrl-C: SIGINT may reach a compiling thread instead
                concurrent.futures.wait([value], timeout=0.5)
            # a failed or cancelled compilation is compiled again below, where the error surfaces (asked,
            # not caught: a Ctrl-C that lands here must propagate)
            value = None if value.cancelled() or value.exception() is not None else value.result()
        if value is None:
            if self.progress is not None:
                with self.progress.compile_step(_name(key)):
                    value = self._compile(key, lower)
            else:
                value = self._compile(key, lower)
        with self._lock:
            self._programs[key] = value
        return value

    def has(self, key) -> bool:
        return key in self._programs

    def compiled(self, key) -> bool:
        """Whether ``key`` is compiled and ready: not unknown, not still compiling, not failed."""
        with self._lock:
            value = self._programs.get(key)
        if isinstance(value, concurrent.futures.Future):
            return value.done() and not value.cancelled() and value.exception() is None
        return value is not None

    def precompile(self, specs, ahead: bool = False) -> None:
        """Trace and compile ``specs`` = [(key, lower)] in the background, in order (keys already
        known are skipped). ``ahead``: programs needed later, which start compiling only once no
        other precompiled program waits (a program needed now is not queued behind them)."""
        todo = []
        with self._lock:
            if self._cancelled.is_set():
                return
            for key, lower in specs:
                if key not in self._programs:
                    fut = concurrent.futures.Future()
                    self._programs[key] = fut
                    todo.append((key, fut, lower))
                    if not ahead:
                        self._n_urgent += 1
                        fut.add_done_callback(self._urgent_done)
        if not todo:
            return
        queued = self.serial and not ahead  # reported when its compilation starts, not now
        if self.progress is not None and not queued:
            for i, (key, fut, _) in enumerate(todo):
                self.progress.track(_name(key), fut, left=len(todo) - 1 - i)
        with self._lock:
            if self._pool is None:
                self._pool = concurrent.futures.ThreadPoolExecutor(max(1, self.workers), thread_name_prefix="lepjax-compile")
            pool = self._pool

        def fail(fut, e):
            with self._lock:
                if not fut.done():  # not cancelled meanwhile
                    fut.set_exception(e)

        def compile_one(key, fut, lowered, t_trace):
            try:
                value = self._compile(key, lowered)
                self.compile_s[key] += t_trace
                with self._lock:
                    if not fut.done():
                        fut.set_result(value)
            except BaseException as e:  # noqa: BLE001
                fail(fut, e)

        def trace(lower):
            """(lowered or the exception it raised, seconds)"""
            t0 = time.perf_counter()
            try:
                return lower(), time.perf_counter() - t0
            except BaseException as e:  # noqa: BLE001
                return e, 0.0

        def trace_and_compile(key, fut, lower):  # serial: in the one worker
            with self._lock:
                self._queued -= 1
                left = self._queued
            if self._cancelled.is_set() or fut.done():
                return
            if self.progress is not None:
                self.progress.track(_name(key), fut, left=left)
            lowered, t_trace = trace(lower)
            if isinstance(lowered, BaseException):
                fail(fut, lowered)
            else:
                compile_one(key, fut, lowered, t_trace)

        if queued:  # in this order, behind what was asked before
            with self._lock:
                self._queued += len(todo)
            for key, fut, lower in todo:
                try:
                    pool.submit(trace_and_compile, key, fut, lower)
                except RuntimeError:  # cancelled
                    break
            return

        def trace_all():  # traced here, compiled by the workers
            if ahead:
                with self._lock:
                    self._urgent.wait_for(lambda: self._n_urgent == 0 or self._cancelled.is_set())
            for key, fut, lower in todo:
                if self._cancelled.is_set():
                    break
                lowered, t_trace = trace(lower)
                if isinstance(lowered, BaseException):
                    fail(fut, lowered)
                    continue
                try:
                    pool.submit(compile_one, key, fut, lowered, t_trace)
                except RuntimeError:  # cancelled while this one traced
                    break

        threading.Thread(target=trace_all, name="lepjax-trace", daemon=True).start()

    def _urgent_done(self, _fut) -> None:
        with self._lock:
            self._n_urgent -= 1
            self._urgent.notify_all()

    def cancel(self) -> None:
        """Compile nothing more in the background (Ctrl-C): queued programs are dropped; one XLA is
        compiling now finishes, and Python waits for it at exit (the ``lepjax`` command does not)."""
        with self._lock:
            self._cancelled.set()
            for key, value in list(self._programs.items()):
                if isinstance(value, concurrent.futures.Future) and not value.done():
                    value.cancel()  # whoever waits on it compiles it in its own thread instead
                    del self._programs[key]
            self._urgent.notify_all()
            pool = self._pool
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)


def _name(key) -> str:
    """A program's name for people: the parts of its key that are words ("noise.0 chunk")."""
    parts = key if isinstance(key, tuple) else (key,)
    return " ".join(str(p) for p in parts if not (isinstance(p, str) and len(p) == 16 and p.isalnum() and not p.isalpha()))


__all__ = ["Registry", "COMPILE_WORKERS", "CPU_FAST_COMPILE"]
