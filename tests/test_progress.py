"""lepjax.runtime.progress: compile lines with programs left and elapsed times, a heartbeat, bars."""
import concurrent.futures
import io
import time

import pytest

from lepjax.runtime.progress import Progress, format_seconds


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_format_seconds_reads_as_a_person_reads_it():
    assert [format_seconds(s) for s in (0, 4.4, 59.6, 80, 3599, 3725)] == ["0s", "4s", "1m00s", "1m20s", "59m59s",
                                                                           "1h02m"]


def test_compiling_says_what_and_how_many_are_left_then_how_long():
    out, clock = io.StringIO(), Clock()
    p = Progress(stream=out, clock=clock, heartbeat_s=1000)
    p.note("reach PPO stage: not run before, starting")
    p.compiling("ppo_reach chunk", left=3)
    clock.t += 80
    assert p.heartbeat_lines() == ["  still compiling ppo_reach chunk (3 left after it), 1m20s"]
    p.compiled("ppo_reach chunk")
    assert p.heartbeat_lines() == []
    p.close()
    assert out.getvalue().splitlines() == ["reach PPO stage: not run before, starting",
                                           "compiling ppo_reach chunk (3 more after it)",
                                           "compiled ppo_reach chunk in 1m20s"]


def test_heartbeat_prints_while_a_compile_runs_and_stops():
    out = io.StringIO()
    with Progress(stream=out, heartbeat_s=0.05) as p:
        with p.compile_step("slow program", left=1):
            time.sleep(0.3)
    beats = [ln for ln in out.getvalue().splitlines() if ln.startswith("  still compiling slow program (1 left")]
    assert len(beats) >= 2, out.getvalue()
    n = len(out.getvalue())
    time.sleep(0.15)
    assert len(out.getvalue()) == n  # closed: no more lines
    assert out.getvalue().splitlines()[-1].startswith("compiled slow program in ")


def test_track_reports_a_background_compilation_and_its_failure():
    out = io.StringIO()
    p = Progress(stream=out, heartbeat_s=1000)
    ok, bad = concurrent.futures.Future(), concurrent.futures.Future()
    p.track("a", ok, left=1)
    p.track("b", bad)
    ok.set_result(object())
    bad.set_exception(RuntimeError("boom"))
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[:2] == ["compiling a (1 more after it)", "compiling b"]
    assert lines[2].startswith("compiled a in ") and lines[3] == "compiling b failed; it is compiled again when it is needed"


def test_training_bar_and_silence():
    out = io.StringIO()
    p = Progress(stream=out)
    assert list(p.training("ddpg reach", 3)) == [0, 1, 2]
    assert "training ddpg reach" in out.getvalue() and "3/3" in out.getvalue()
    quiet = io.StringIO()
    q = Progress(enabled=False, stream=quiet)
    q.note("x")
    with q.compile_step("y"):
        pass
    assert list(q.training("z", 2)) == [0, 1] and quiet.getvalue() == ""
    with pytest.raises(ValueError, match="heartbeat_s"):
        Progress(heartbeat_s=0)


class SlowStream(io.StringIO):
    """A stream whose every write yields the GIL, so lines written from several threads at once interleave
    unless each line is written whole."""

    def write(self, s):
        time.sleep(0.0005)
        return super().write(s)


def test_lines_from_many_threads_stay_whole():
    """Notes from threads at once (compile callbacks, the heartbeat, the campaign's unit lines): every
    line comes out whole, as a log parser reads it."""
    out = SlowStream()
    p = Progress(stream=out, heartbeat_s=1000)

    def notes(k):
        for i in range(20):
            p.note(f"[note {k}] line {i}")

    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        for f in [pool.submit(notes, k) for k in range(4)]:
            f.result()
    ours = out.getvalue().splitlines()
    assert len(ours) == 80 and all(ln.startswith("[note ") and ln.count("[note") == 1 for ln in ours), ours[:5]
