"""``lepjax.experiments.bench`` and ``lepjax bench``: the numbers BENCHMARKS.md quotes, measured on
tiny batches (the point mass for the agents: cheap compiles; the KUKA reach task for env vs bare
MJX). Stored-run timings are tested with the fig3 run in test_experiments."""
import json
from pathlib import Path

import numpy as np
import pytest

from lepjax.cli import main as cli_main
from lepjax.experiments import bench, device_trace


def test_env_rates_against_the_bare_mjx_loop():
    (row,) = bench.env_rates("reach", [2], steps=4, repeats=1)
    assert row["task"] == "reach" and row["lanes"] == 2 and row["ctrl_steps_per_call"] == 4
    assert row["env_ctrl_steps_per_s"] > 0 and row["bare_ctrl_steps_per_s"] > 0 and row["compile_bare_s"] > 0
    assert row["env_over_bare"] == pytest.approx(row["env_ctrl_steps_per_s"] / row["bare_ctrl_steps_per_s"])
    assert "| reach | 2 |" in bench.env_table([row])
    (pm,) = bench.env_rates("pointmass", [3], steps=5, repeats=1)  # no MJX model: no bare line
    assert "bare_ctrl_steps_per_s" not in pm and pm["env_ctrl_steps_per_s"] > 0


def test_train_rates_for_every_algorithm():
    rows = bench.train_rates("pointmass", ["ddpg", "ppo", "lep"], [2], repeats=1, ddpg_cycles=2, replay=1000,
                             num_envs=2, lep_h=4)
    assert [(r["agent"], r["noise"]) for r in rows] == [("ddpg", "gaussian"), ("ppo", None), ("lep", "h4")]
    for r in rows:
        assert r["lanes"] == 2 and r["num_envs"] == 2 and r["losses_finite"] and r["task"] == "pointmass"
        assert r["train_steps_per_s"] > 0 and r["incl_eval_steps_per_s"] <= r["train_steps_per_s"] * (1 + 1e-9)
        assert set(r["compile_s"]) == {"init", "chunk", "eval"} and r["lower_compile_s"] > 0
        assert r["state_bytes"] > 0 and r["host_peak_rss_bytes"] > 0
    ddpg_row, ppo_row, lep_row = rows
    assert ddpg_row["chunk_steps_per_lane"] == 2 * 100 * 2 and ddpg_row["grad_steps_per_lane"] == 2 * 50
    assert ppo_row["chunk_steps_per_lane"] == 2048 and ppo_row["grad_steps_per_lane"] == 10 * 32
    assert lep_row["state_bytes"] > ddpg_row["state_bytes"]  # each lane carries its LSTM
    table = bench.train_table(rows)
    assert "ddpg + LEP (h4), 2 envs/lane" in table and "| ppo, 2 envs/lane |" in table
    with pytest.raises(ValueError, match="unknown agent 'sac'"):
        bench.TrainCase("sac", None, 1, None)
    with pytest.raises(ValueError, match=r"must divide 2048 \(Baselines. batch\), got 3"):
        bench.train_rates("pointmass", ["ppo"], [1], num_envs=3)


def test_cli_bench_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert cli_main(["bench", "env", "train", "--task", "pointmass", "--lanes", "2", "--steps", "5", "--repeats",
                     "1", "--agents", "ppo", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| pointmass | 2 |" in text and "| ppo | 2 |" in text and "peak memory" in text
    doc = json.loads(out.read_text())
    assert doc["env"][0]["lanes"] == 2 and doc["train"][0]["agent"] == "ppo" and doc["meta"]["git_commit"]
    assert np.isfinite(doc["train"][0]["train_steps_per_s"]) and doc["device"]["device_count"] >= 1
    assert cli_main(["bench", "walltime"]) == 2
    assert "unknown part(s) ['walltime']" in capsys.readouterr().err
    assert cli_main(["bench", "runs"]) == 2 and "--runs DIR" in capsys.readouterr().err
    assert cli_main(["bench", "runs", "--runs", str(tmp_path / "nothing")]) == 2


def _bench_script(name: str):
    """experiments/bench/<name>.py as a module (a script, not part of the package)."""
    import importlib.util  # noqa: PLC0415

    path = Path(__file__).resolve().parents[1] / "experiments" / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_kernel_counts_per_loop_body():
    """Two scans of different bodies: one loop body each, the bigger first, its kernels named by source."""
    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    def program(x, w):
        def small(c, _):
            return jnp.sin(c) * 2.0, None

        def big(c, _):
            h = jnp.tanh(c @ w)
            g = jnp.exp(-jnp.cumsum(h, axis=1))
            return jnp.sort(h + g @ w.T, axis=1), None

        x, _ = jax.lax.scan(small, x, None, length=7)
        x, _ = jax.lax.scan(big, x, None, length=5)
        return x

    x, w = jnp.ones((4, 8)), jnp.ones((8, 8)) / 8
    counts = _bench_script("profile_iteration").kernel_counts(jax.jit(program).lower(x, w).compile())
    assert counts["while"] == 2 and len(counts["loop_bodies"]) == 2, counts
    big, small = counts["loop_bodies"]
    assert big["kernels"] > small["kernels"] >= 1
    assert big["ops"].get("sort", 0) >= 1 and "sort" not in small["ops"]
    assert sum(big["by_source"].values()) <= big["kernels"]


def test_trace_time_is_attributed_to_the_loop_body_each_kernel_runs_in(tmp_path):
    """``loop_of_ops`` on a compiled program (CPU): a scan holding a ``switch`` and a sort, then a
    second scan; every kernel of the first loop's branches maps to that loop's body, the second's to
    its own, the final multiply to no loop. ``time_by_loop`` then sums a trace's kernel time per body
    (a synthetic trace over those instruction names, parsed by ``device_trace.summary``); kernels a
    command buffer replays go to the loop of the fusion they are named after, the buffer's others
    (a GEMM) with them, and a buffer without a named kernel stays unattributed."""
    import gzip  # noqa: PLC0415

    import jax  # noqa: PLC0415
    import jax.numpy as jnp  # noqa: PLC0415

    mod = _bench_script("profile_iteration")

    def program(x, w, i):
        def first(c, _):
            c = jax.lax.switch(i, [lambda c: jnp.sin(c) @ w, lambda c: jnp.cos(c) @ w.T], c)
            return jnp.sort(c, axis=1), None

        def second(c, _):
            return jnp.exp(-c) @ w, None

        x, _ = jax.lax.scan(first, x, None, length=5)
        x, _ = jax.lax.scan(second, x, None, length=3)
        return x * 3.0

    text = jax.jit(program).lower(jnp.ones((4, 8)), jnp.ones((8, 8)), 0).compile().as_text()
    loop_of = mod.loop_of_ops(text)
    lines = [line for lines in mod._computations(text).values() for line in lines
             if mod._opcode(line) in ("fusion", "sort", "custom-call", "dot") and 'op_name="' in line]
    src = {line.split(" = ")[0].split()[-1].lstrip("%"): line.split('op_name="')[1].split('"')[0] for line in lines}
    reached = {op: loop_of[op] for op in src if op in loop_of}
    branch = {reached[op] for op in reached if "branch_" in src[op]}  # both branches of the switch
    (first_loop,) = branch
    (second_loop,) = {reached[op] for op in reached if src[op].endswith("/exp")}
    assert first_loop and second_loop and first_loop != second_loop, reached
    assert all(reached[op] == first_loop for op in reached if "sort" in src[op])
    assert "" in reached.values()  # the x * 3 after both loops
    names = {loop: [op for op in reached if reached[op] == loop] for loop in (first_loop, second_loop, "")}
    x = lambda name, op, ts, dur: {"ph": "X", "pid": 1, "tid": 1, "name": name, "ts": ts, "dur": dur,  # noqa: E731
                                   "args": {"hlo_op": op} if op else {}}
    events = [{"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/device:GPU:0"}},
              x("k1", names[first_loop][0], 0, 40), x("k1", names[first_loop][0], 50, 20),
              x("k2", names[second_loop][0], 80, 30),
              x("k3", names[""][0], 120, 6), x("k4", "no_such_op.7", 130, 3), x("k5", None, 140, 1),
              # a command buffer replaying a second-loop fusion (named as its kernel) and a cuBLAS kernel
              x(mod._kernel_name(names[second_loop][0]), "command_buffer_3", 150, 8),
              x("sm80_xmma_gemm", "command_buffer_3", 160, 4), x("cublas_only", "command_buffer_9", 170, 2)]
    d = tmp_path / "plugins" / "profile" / "run"
    d.mkdir(parents=True)
    with gzip.open(d / "h.trace.json.gz", "wt") as f:
        json.dump({"traceEvents": events}, f)
    s = device_trace.summary(tmp_path)
    assert s["by_hlo_op"][names[first_loop][0]] == {"count": 2, "total_us": 60.0}
    rows = mod.time_by_loop(s["by_hlo_op"], loop_of, s["kernel_us"])  # command buffers unattributed
    got = {r["loop"]: (r["us"], r["kernels"]) for r in rows}
    assert got == {first_loop[:60]: (60.0, 2), second_loop[:60]: (30.0, 1), "(outside loops)": (6.0, 1),
                   "(unattributed)": (3.0 + 8 + 4 + 2, 4)}
    assert [r["loop"] for r in rows][0] == first_loop[:60] and rows[0]["share"] == pytest.approx(60 / 114)
    assert s["by_hlo_op_kernel"]["command_buffer_3"]["sm80_xmma_gemm"] == {"count": 1, "total_us": 4.0}
    rows = mod.time_by_loop(s["by_hlo_op"], loop_of, s["kernel_us"], s["by_hlo_op_kernel"])
    got = {r["loop"]: (r["us"], r["kernels"]) for r in rows}
    assert got == {first_loop[:60]: (60.0, 2), second_loop[:60]: (30.0 + 8 + 4, 3), "(outside loops)": (6.0, 1),
                   "(unattributed)": (3.0 + 2, 2)}


def test_the_stored_h100_profile_solves_for_the_gradient_and_env_step_its_readme_gives():
    """``derive`` on the committed traced profile (H100, 364 lanes x 16 envs): K = 101 against K = 1
    gives the gradient step (0.398 ms) and the env iteration (3.92 ms) that its README and BENCHMARKS
    quote; a K = 1 row without its pair only bounds the env iteration."""
    mod = _bench_script("profile_iteration")
    path = Path(__file__).resolve().parents[1] / "experiments/results/gpu/profile_trace_h100_2026-12-24/profile.json"
    rows = json.loads(path.read_text())["rows"]
    (d,) = mod.derive(rows, cycles=1)
    assert (d["L"], d["E"]) == (364, 16)
    assert d["t_grad_ms"] == pytest.approx(0.398, abs=5e-4) and d["t_env_ms"] == pytest.approx(3.924, abs=5e-4)
    (alone,) = mod.derive([r for r in rows if r["spec"].endswith(":1")], cycles=1)
    assert "t_grad_ms" not in alone and alone["t_env_ms_upper"] == pytest.approx(3.928, abs=5e-4)


def test_opcode_of_hlo_lines_with_tuple_shapes():
    """A multi-output fusion's tuple shape (spaces, nested parentheses) does not hide its opcode."""
    opcode = _bench_script("profile_iteration")._opcode
    assert opcode("  %f.2 = (f32[4,1]{1,0}, (s32[], f32[2]{0})) fusion(%a, %b), kind=kLoop") == "fusion"
    assert opcode("  ROOT %d = f32[4,8]{1,0} dot(%x, %w), lhs_contracting_dims={1}") == "dot"
    assert opcode("  %c = s32[] constant(0)") == "constant"
    assert opcode("}") is None


def test_bench_compile_waits_for_its_turn(tmp_path):
    """``bench_compile.wait_for`` returns only once every named file exists, and says how long it waited."""
    import threading  # noqa: PLC0415

    mod = _bench_script("bench_compile")
    a, b = tmp_path / "a.done", tmp_path / "b.done"
    a.touch()
    threading.Timer(0.3, b.touch).start()
    row = mod.wait_for([a, b], poll_s=0.05)
    assert b.exists() and row["seconds"] >= 0.25 and row["waited_for"] == [str(a), str(b)]
    assert mod.wait_for([], poll_s=0.05)["seconds"] < 0.05


def test_profile_iteration_cases_parse_or_name_the_bad_one():
    parse = _bench_script("profile_iteration").parse_case
    assert parse("lep:320:16:1") == ("lep", 320, 16, 1, "baselines")
    assert parse("ddpg:80:16:101:lillicrap") == ("ddpg", 80, 16, 101, "lillicrap")
    assert parse("ddpg.param_noise:300:16:1") == ("ddpg.param_noise", 300, 16, 1, "baselines")
    for bad in ("x", "sac:1:1:1", "ddpg:400:16", "ddpg:4oo:16:1", "ddpg:80:16:1:nosuch", "ddpg.nosuch:1:1:1",
                "lep.pink:1:1:1"):
        with pytest.raises(SystemExit, match=f"--cases '{bad}': want agent:lanes:envs:K"):
            parse(bad)


def test_profile_iteration_compiles_with_mjx_cholesky_and_records_it(tmp_path):
    """``--cholesky mjx`` (the env as shipped up to session 37) compiles a case and records the flag,
    so one call can time the shipped env against it; a bad kind is one argparse line."""
    mod = _bench_script("profile_iteration")
    out = tmp_path / "p.json"
    mod.main(["--task", "reach", "--cases", "ddpg:2:2:1", "--cycles", "1", "--replay", "1000", "--cholesky", "mjx",
              "--compile-only", "--out", str(out)])
    doc = json.loads(out.read_text())
    assert doc["meta"]["config"]["cholesky"] == "mjx" and doc["kernels"]["ddpg:2:2:1"]["loop_bodies"]
    with pytest.raises(SystemExit):
        mod.main(["--cholesky", "lapack", "--out", str(out)])


def test_bench_lep_fit_times_both_fits_and_refuses_a_bad_chunk(tmp_path):
    """``bench_lep_fit``: rows for one program per h and for all h in one program (whose LEPs agree to
    float rounding), then their ratio; a step count that is no multiple of a chunk is one line."""
    mod = _bench_script("bench_lep_fit")
    with pytest.raises(SystemExit, match="--steps 5 must be a multiple of --eval-every 2"):
        mod.main(["--steps", "5", "--eval-every", "2"])
    out = tmp_path / "fit.json"
    mod.main(["--hs", "2", "5", "--steps", "4", "--eval-every", "2", "--batch", "4", "--hidden", "4",
              "--trajectories", "8", "--json", str(out)])
    one, together, ratio = json.loads(out.read_text())
    assert (one["mode"], together["mode"]) == ("one_by_one", "together") and one["hs"] == [2, 5]
    np.testing.assert_allclose(one["final_val_nll"], together["final_val_nll"], rtol=1e-4, atol=1e-5)
    assert ratio["wall_ratio_together"] == pytest.approx(together["wall_s"] / one["wall_s"])


def test_probe_physics_times_a_table_free_task(tmp_path, monkeypatch):
    """``probe_physics`` builds every variant from the scene with the table, which every task's env uses:
    a reach row (no table contact) is timed, where the arm-alone model once raised an IndexError; MJX's
    own Cholesky (cusolver) gives the rewards of the shipped written-out one; each row counts its kernels per loop body."""

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "experiments" / "bench"))
    out = tmp_path / "physics.json"
    assert _bench_script("probe_physics").main(
        ["--variants", "base", "cusolver", "--tasks", "reach", "--batches", "2", "--chunk", "2", "--target-s", "0.001",
         "--max-chunks", "1", "--repeats", "1", "--out", str(out)]) == 0
    base, cusolver = json.loads(out.read_text())["rows"]
    assert (base["task"], base["batch"], base["contact_frac"]) == ("reach", 2, 0.0) and base["ms_per_ctrl_step"] > 0
    assert cusolver["variant"] == "cusolver" and cusolver["reward_mean"] == pytest.approx(base["reward_mean"], rel=1e-4)
    assert all(len(r["kernels_per_loop_body"]) >= 2 for r in (base, cusolver))  # the control step and its physics


def test_a_train_case_takes_the_ddpg_preset():
    from lepjax import envs

    env = envs.make("pointmass")
    lil = bench.TrainCase("ddpg", "gaussian", 1, env, preset="lillicrap")
    assert lil.config.hidden == (400, 300) and lil.name.startswith("ddpg:gaussian:lillicrap")
    assert bench.TrainCase("lep", None, 1, env, preset="lillicrap", lep_h=4).config.hidden == (400, 300)
    assert bench.TrainCase("ddpg", "gaussian", 1, env).config.hidden == (64, 64)


def test_device_trace_summary_reads_busy_time_top_kernels_and_copies(tmp_path):
    """The trace parser: device events only (not the host's), busy time as the union of overlapping
    intervals, copies apart, kernels ranked by total time; a trace without device events says so."""
    import gzip  # noqa: PLC0415

    meta = [{"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/device:GPU:0"}},
            {"ph": "M", "name": "process_name", "pid": 2, "args": {"name": "/host:CPU"}}]
    x = lambda pid, name, ts, dur, **a: {"ph": "X", "pid": pid, "tid": 7, "name": name, "ts": ts, "dur": dur, "args": a}  # noqa: E731
    events = meta + [x(1, "fusion_1", 0, 10, hlo_op="fusion.1", hlo_module="jit_chunk"), x(1, "fusion_1", 5, 10),
                     x(1, "gemm", 40, 30), x(1, "MemcpyD2H", 80, 5), x(1, "fusion_1", 95, 5),
                     x(2, "PjitFunction(chunk)", 0, 1000)]
    d = tmp_path / "plugins" / "profile" / "run"
    d.mkdir(parents=True)
    with gzip.open(d / "host.trace.json.gz", "wt") as f:
        json.dump({"traceEvents": events}, f)
    s = device_trace.summary(tmp_path, top=2)
    assert s["device_processes"] == ["/device:GPU:0"] and s["events"] == 5
    assert s["span_us"] == 100 and s["busy_us"] == 15 + 30 + 5 + 5 and s["busy_fraction"] == pytest.approx(0.55)
    assert (s["kernels"], s["kernel_us"], s["copies"], s["copy_us"]) == (4, 55.0, 1, 5.0)
    assert s["copies_by_name"] == {"MemcpyD2H": {"count": 1, "total_us": 5.0}}
    top = [(r["name"], r["count"], r["total_us"]) for r in s["top"]]
    assert top == [("gemm", 1, 30.0), ("fusion_1", 3, 25.0)]
    assert s["top"][1]["hlo_op"] == "fusion.1" and s["top"][1]["mean_us"] == pytest.approx(25 / 3)
    with gzip.open(d / "host.trace.json.gz", "wt") as f:
        json.dump({"traceEvents": meta + [x(2, "PjitFunction(chunk)", 0, 1000)]}, f)
    assert device_trace.summary(tmp_path) == {"trace": str(d / "host.trace.json.gz"),
                                                    "device_processes": ["/device:GPU:0"], "events": 0}
    with pytest.raises(ValueError, match="no \\*.trace.json.gz"):
        device_trace.summary(tmp_path / "plugins" / "none")
