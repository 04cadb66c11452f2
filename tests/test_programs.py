"""lepjax.runtime.programs: programs compiled ahead in the background, and dropped on Ctrl-C."""
import io
import threading

import jax
import jax.numpy as jnp
import numpy as np

from lepjax.runtime.programs import Registry
from lepjax.runtime.progress import Progress


def _lower(k, gate=None):
    def lower():
        if gate is not None:
            gate.wait(60)
        return jax.jit(lambda x: x * k + 1.0).lower(jnp.zeros(3))
    return lower


def test_precompiled_programs_are_used_and_cancel_drops_the_queued_ones():
    out = io.StringIO()
    reg = Registry(progress=Progress(stream=out, heartbeat_s=1000))
    reg.precompile([("a", _lower(2.0))])
    assert float(reg.get("a", _lower(2.0))(jnp.ones(3))[0]) == 3.0  # from the background
    gate = threading.Event()
    reg.precompile([("b", _lower(3.0, gate)), ("c", _lower(4.0))])  # b traces until the gate opens
    reg.cancel()
    gate.set()
    assert not reg.has("b") and not reg.has("c")  # queued: dropped, never compiled behind
    assert float(reg.get("c", _lower(4.0))(jnp.ones(3))[0]) == 5.0  # compiled here when needed
    reg.precompile([("d", _lower(5.0))])
    assert not reg.has("d")  # nothing starts after a cancel
    reg.progress.close()
    assert "failed" not in out.getvalue(), out.getvalue()


def test_programs_compiled_ahead_wait_for_the_ones_needed_now():
    reg = Registry(workers=2)
    traced, gate = [], threading.Event()

    def lower(name, k, wait=None):
        def f():
            if wait is not None:
                wait.wait(60)
            traced.append(name)
            return jax.jit(lambda x: x * k).lower(jnp.zeros(2))
        return f

    reg.precompile([("later", lower("later", 2.0))], ahead=True)  # nothing urgent: starts at once
    assert float(reg.get("later", None)(jnp.ones(2))[0]) == 2.0
    reg.precompile([("now", lower("now", 3.0, gate))])
    reg.precompile([("next", lower("next", 4.0))], ahead=True)
    threading.Timer(0.5, gate.set).start()
    assert float(reg.get("next", None)(jnp.ones(2))[0]) == 4.0
    assert traced == ["later", "now", "next"]  # "next" waited for "now" although a compiler was free


def test_a_serial_registry_traces_and_compiles_one_program_at_a_time_in_the_order_asked():
    reg = Registry(workers=4, serial=True)
    busy, seen, lock = [], [], threading.Lock()

    def lower(name, k):
        def f():
            with lock:
                busy.append(name)
                assert len(busy) == 1, busy
            seen.append(name)
            out = jax.jit(lambda x: x * k).lower(jnp.zeros(2))
            with lock:
                busy.remove(name)
            return out
        return f

    def broken():
        raise RuntimeError("bad program")

    reg.precompile([("a", lower("a", 2.0)), ("b", lower("b", 3.0))])
    reg.precompile([("bad", broken), ("c", lower("c", 4.0))])
    assert float(reg.get("c", None)(jnp.ones(2))[0]) == 4.0 and seen == ["a", "b", "c"]
    assert float(reg.get("a", None)(jnp.ones(2))[0]) == 2.0
    try:  # a program that failed in the background is tried again where it is needed, and fails there
        reg.get("bad", broken)
        raise AssertionError("expected the error")
    except RuntimeError as e:
        assert "bad program" in str(e)


def test_a_serial_registry_reports_a_program_when_it_starts_compiling_not_while_it_waits():
    out = io.StringIO()
    reg = Registry(serial=True, progress=Progress(stream=out, heartbeat_s=1000))
    reg.precompile([("a", _lower(2.0)), ("b", _lower(3.0))])
    reg.get("b", None)
    reg.progress.close()
    lines = [ln for ln in out.getvalue().splitlines() if ln.startswith("compil")]
    assert [ln.split(" in ")[0] for ln in lines] == ["compiling a (1 more after it)", "compiled a", "compiling b",
                                                     "compiled b"], lines


def test_compiler_options_per_backend_leave_a_flag_xla_flags_sets_to_it():
    from lepjax.runtime.programs import CPU_FAST_COMPILE, GPU_COMPILER_OPTIONS, compiler_options

    assert compiler_options("cpu") is None
    assert compiler_options("cpu", cpu_fast=True) == CPU_FAST_COMPILE
    assert compiler_options("tpu") is None
    assert compiler_options("gpu", xla_flags="") == GPU_COMPILER_OPTIONS
    assert compiler_options("cuda", xla_flags="") == GPU_COMPILER_OPTIONS
    # a user's flag wins, the other options stay
    assert compiler_options("gpu", xla_flags="--xla_gpu_autotune_level=4 --xla_dump_to=/tmp/x") == {
        "xla_gpu_enable_triton_gemm": False}
    assert compiler_options("gpu", xla_flags="--xla_gpu_autotune_level=4 --xla_gpu_enable_triton_gemm=true") is None
    # every option is one XLA knows: a CPU compile takes the GPU options and computes the same
    f = jax.jit(lambda x: x @ x)
    x = jnp.arange(9.0).reshape(3, 3)
    out = f.lower(x).compile(compiler_options=GPU_COMPILER_OPTIONS)(x)
    np.testing.assert_array_equal(np.asarray(out), np.asarray(x @ x))


def test_compiled_says_ready_only_once_a_program_has_compiled_and_not_if_it_failed():
    """``Registry.compiled``: unknown and still-compiling keys are not ready, a compiled one is, one
    whose compilation failed is not; the campaign's budget then holds a unit compiled ahead to its
    estimate less its compilation (``campaign.budget_estimate_s``), and any other unit to all of it."""
    import concurrent.futures

    from lepjax.experiments import campaign, configs, costs
    from lepjax.experiments import units as U

    reg, gate = Registry(workers=2), threading.Event()
    assert not reg.compiled("a")
    reg.precompile([("a", _lower(2.0, gate))])
    assert reg.has("a") and not reg.compiled("a")  # tracing until the gate opens
    gate.set()
    reg.get("a", _lower(2.0))
    assert reg.compiled("a")

    def broken():
        raise RuntimeError("no such program")
    reg.precompile([("bad", broken)])
    fut = reg._programs["bad"]
    concurrent.futures.wait([fut], timeout=60)
    assert fut.done() and not reg.compiled("bad")

    unit = next(u for u in campaign.plan(configs.preset("paper3")) if u.name == "param_noise.1")
    assert campaign.budget_estimate_s(unit, reg) == unit.est_s
    init_key, chunk_key = U.program_keys(unit)
    reg.precompile([(init_key, _lower(6.0))])
    reg.get(init_key, _lower(6.0))
    assert campaign.budget_estimate_s(unit, reg) == unit.est_s  # its chunk still to compile
    reg.precompile([(chunk_key, _lower(7.0))])
    reg.get(chunk_key, _lower(7.0))
    g = costs.GPU_COST
    assert campaign.budget_estimate_s(unit, reg) == unit.est_s - costs.compile_s("param_noise")
    assert costs.compile_s("param_noise") == g["compile_s"] * g["param_noise_compile_factor"] > costs.compile_s("noise")
