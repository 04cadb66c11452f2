"""What a long command tells its user while it runs: what is compiling, how many programs are left,
how long it has taken, and a bar per training loop.

    progress = Progress()                                  # enabled=False: silent (tests, verbose=False)
    progress.note("reach PPO stage: not run before, starting")
    progress.compiling("ppo_reach train chunk", left=3)    # "compiling ppo_reach train chunk (3 more after it)"
    ...                                                    # every HEARTBEAT_S: "  still compiling ... 1m20s"
    progress.compiled("ppo_reach train chunk", 81.4)       # "compiled ppo_reach train chunk in 1m21s"
    for _ in progress.training("ppo_reach", total_chunks=8):   # a tqdm bar, shown once compilation is done
        state = chunk(state)
    progress.close()

``track(name, future, left)`` does compiling / compiled for a background compilation (a
``concurrent.futures.Future``); ``with progress.compile_step(name, left): fn.lower(...).compile()``
for a compilation in this thread. Lines go to stderr (stdout stays for tables and results), each
written whole; the heartbeat runs in one daemon thread, started on the first compilation and stopped by ``close``.
"""
import contextlib
import sys
import threading
import time

_LINE_LOCK = threading.Lock()  # every Progress's lines, whole

HEARTBEAT_S = 15.0  # ours: often enough that a wait never looks hung, rare enough not to flood a log


def format_seconds(seconds: float) -> str:
    """``45s``, ``1m20s``, ``2h05m``: elapsed times as a person reads them."""
    s = int(round(max(0.0, float(seconds))))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def _left_text(left: int) -> str:
    return "" if not left else f" ({left} more after it)"


class Progress:
    """Progress lines and bars of one command (see the module docstring). ``stream``: where lines go
    (default stderr); ``clock``: seconds (monotonic), replaceable in tests."""

    def __init__(self, enabled: bool = True, stream=None, heartbeat_s: float = HEARTBEAT_S, clock=time.monotonic):
        if heartbeat_s <= 0:
            raise ValueError(f"Progress: heartbeat_s must be > 0 seconds, got {heartbeat_s!r}")
        self.enabled, self.heartbeat_s, self.clock = enabled, float(heartbeat_s), clock
        self._stream = stream
        self._active = {}  # name -> (start time, programs left after it)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None

    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stderr

    def _print(self, text: str) -> None:
        """One whole line in one write, under ``_LINE_LOCK``: lines from several threads (compile
        callbacks, the heartbeat, units side by side) never interleave. (Not tqdm's lock: with it, the
        Ctrl-C test once did not exit, in a loaded full run; the cause is not known.)"""
        if self.enabled:
            with _LINE_LOCK:
                self.stream.write(text + "\n")
                self.stream.flush()

    def note(self, msg: str) -> None:
        """One line of what is happening, in plain words."""
        self._print(msg)

    def compiling(self, name: str, left: int = 0) -> None:
        """``name`` starts compiling, with ``left`` programs still to compile after it."""
        with self._lock:
            self._active[name] = (self.clock(), int(left))
        self._print(f"compiling {name}{_left_text(left)}")
        self._start_heartbeat()

    def compiled(self, name: str, seconds: float = None) -> None:
        """``name`` is compiled (``seconds``: its compile time; default: since ``compiling``)."""
        with self._lock:
            start, _ = self._active.pop(name, (None, 0))
        if seconds is None and start is not None:
            seconds = self.clock() - start
        self._print(f"compiled {name}" + (f" in {format_seconds(seconds)}" if seconds is not None else ""))

    @contextlib.contextmanager
    def compile_step(self, name: str, left: int = 0):
        """``with progress.compile_step(name, left): ...``: compiling, then compiled (also on error,
        without a time)."""
        self.compiling(name, left)
        ok = False
        try:
            yield
            ok = True
        finally:
            if ok:
                self.compiled(name)
            else:
                with self._lock:
                    self._active.pop(name, None)

    def track(self, name: str, future, left: int = 0):
        """Report a background compilation: compiling now, compiled when ``future`` completes (a
        failure prints "compiling NAME failed", its error surfaces where the result is used; a cancelled one
        prints nothing)."""
        self.compiling(name, left)

        def done(f):
            if f.cancelled() or f.exception() is not None:
                with self._lock:
                    self._active.pop(name, None)
                if not f.cancelled():  # cancelled: the run is being interrupted
                    self._print(f"compiling {name} failed; it is compiled again when it is needed")
            else:
                self.compiled(name)

        future.add_done_callback(done)
        return future

    def heartbeat_lines(self) -> list:
        """The lines one heartbeat prints now: one per compilation under way."""
        now = self.clock()
        with self._lock:
            active = list(self._active.items())
        return [f"  still compiling {name}{'' if not left else f' ({left} left after it)'}, "
                f"{format_seconds(now - start)}" for name, (start, left) in active]

    def _start_heartbeat(self) -> None:
        if not self.enabled or self._thread is not None:
            return
        self._thread = threading.Thread(target=self._beat, name="lepjax-progress", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            for line in self.heartbeat_lines():
                self._print(line)

    def training(self, name: str, total_chunks: int, unit: str = "chunk"):
        """A tqdm bar over ``range(total_chunks)`` labelled "training NAME" (plain range when disabled)."""
        if not self.enabled:
            return range(total_chunks)
        from tqdm.auto import tqdm

        return tqdm(range(total_chunks), total=total_chunks, desc=f"training {name}", unit=unit, leave=True,
                    mininterval=2.0, file=self.stream)

    def close(self) -> None:
        """Stop the heartbeat (the object can be used again: it restarts on the next compilation)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._thread = None
        self._stop = threading.Event()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


__all__ = ["HEARTBEAT_S", "Progress", "format_seconds"]
