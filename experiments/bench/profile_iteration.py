"""Where one DDPG / PPO training iteration spends its time on a GPU (issue 14, part 3).

A DDPG cycle is ``rollout_steps`` (100) env iterations (every lane's E envs stepped together, the
noise drawn, the replay written) and then ``train_steps`` gradient steps. The step is latency-bound,
so the cost of a cycle is about 100 t_env(B = L x E) + K t_grad(L). This script times chunks of the
real programs (``lepjax.experiments.bench.TrainCase``) that differ only in K, and solves for
t_env and t_grad:

    chunk(K) - eval = n_cycles * (100 t_env + K t_grad)

Cases (force task: the table, as in the contact tasks): DDPG Gaussian (or another noise,
``ddpg.param_noise``) at (L, E, K) for K in {1, 101}; DDPG + LEP (h 25) at K = 1 (the LSTM's cost
per env step); PPO at (L, E). Programs are
lowered one after the other, compiled in ``--compile-threads`` threads, then run one at a time.
It also counts the kernels of each compiled chunk (``kernel_counts``: per while-loop body, so the env
step's and the gradient step's apart), with ``--compile-only`` too: that needs no GPU time beyond the
compiler's, so it can run beside a campaign worker.

    python experiments/bench/profile_iteration.py --out $OUT/profile.json

``--trace`` runs one more chunk of each case under ``jax.profiler`` and records what the GPU did
(``device_trace.summary``): the fraction of the chunk it was busy (the rest it waited on the host:
launches, while-loop conditions read back) and the kernels that took the most time. A latency-bound
step shows a low busy fraction (then fewer launches or CUDA graphs pay); a high one says the kernels
themselves are slow. Every kernel is one trace event, so trace short chunks (``--cycles 1``). The
kernels' time is also split by the while-loop body each runs in (``loop_of_ops``, ``time_by_loop``:
the env step, its physics, the gradient step), so one case alone (``--cases ddpg:364:16:101``, one
compilation) says how long the gradient step's kernels take: its body's time / (K x cycles).
"""
import argparse
import concurrent.futures
import json
import re
import tempfile
import time
from pathlib import Path

import lepjax  # noqa: E402,F401

import jax  # noqa: E402

from lepjax import envs, replay  # noqa: E402
from lepjax.agents import ddpg  # noqa: E402
from lepjax.envs.kuka import CHOLESKY_KINDS  # noqa: E402
from lepjax.exploration import NOISE_NAMES  # noqa: E402
from lepjax.experiments import device_trace  # noqa: E402
from lepjax.experiments.bench import TrainCase  # noqa: E402
from lepjax.io import atomic_write_text, run_metadata  # noqa: E402


KERNEL_OPS = ("fusion", "custom-call", "dot", "copy", "gather", "scatter", "dynamic-update-slice", "reduce",
              "reduce-window", "concatenate", "slice", "transpose", "sort")
"""Top-level HLO instructions of a computation that run as (at least) one kernel each: the kernel-count
proxy (ours). Tuple plumbing, bitcasts, constants and parameters run none."""


def _computations(text: str) -> dict:
    """{computation name: its instruction lines} of a compiled program's HLO text."""
    comps, cur = {}, None
    for line in text.splitlines():
        if not line.startswith(" "):
            m = re.match(r"^(?:ENTRY )?%?(\S+) .*\{$", line)
            if m:
                cur = comps.setdefault(m.group(1), [])
            continue
        if cur is not None:
            cur.append(line)
    return comps


def _opcode(line: str):
    """The HLO opcode of an instruction line (``%x = SHAPE opcode(...)``; a tuple SHAPE, as a multi-output
    fusion's, may hold spaces and nested parentheses), or None."""
    _, eq, rest = line.partition(" = ")
    if not eq:
        return None
    if rest.startswith("("):  # skip the tuple shape
        depth = 0
        for i, ch in enumerate(rest):
            depth += (ch == "(") - (ch == ")")
            if depth == 0:
                rest = rest[i + 1:]
                break
    m = re.match(r"\s*(?:\S+\s+)??([\w\-]+)\(", rest)
    return m.group(1) if m else None


def _kernels(lines) -> dict:
    """{op: count} of the kernel-running instructions among ``lines``, and "by_source": the ten op names
    (jax's metadata, the part below the loop) that most of them come from."""
    ops, src = {}, {}
    for line in lines:
        op = _opcode(line)
        if op not in KERNEL_OPS:
            continue
        ops[op] = ops.get(op, 0) + 1
        name = re.search(r'op_name="([^"]+)"', line)
        name = re.sub(r"\[.*?\]", "", name.group(1).split("/while/body/")[-1]) if name else "?"
        src[name] = src.get(name, 0) + 1
    top = sorted(src.items(), key=lambda kv: -kv[1])[:10]
    return {"kernels": sum(ops.values()), "ops": ops, "by_source": dict(top)}


def kernel_counts(compiled) -> dict:
    """Kernels of a compiled program (HLO text): the whole program's fusions / custom calls / while
    loops, and per while loop body (the eight with the most kernels, on a DDPG chunk the env step, its
    physics and the gradient step) its kernels per iteration (inner loops counted once) and their sources."""
    try:
        text = compiled.as_text()
    except Exception as e:  # noqa: BLE001  (some backends keep no text)
        return {"error": str(e)}
    comps = _computations(text)
    bodies = {m.group(1) for m in re.finditer(r" while\(.*?body=%?([\w.\-]+)", text)}
    loops = sorted((dict(_kernels(comps[b]), body=b[:60]) for b in bodies if b in comps), key=lambda d: -d["kernels"])[:8]
    opcodes = [_opcode(line) for lines in comps.values() for line in lines]
    return {"fusion": opcodes.count("fusion"), "custom_call": opcodes.count("custom-call"),
            "while": len(re.findall(r" while\(", text)), "hlo_chars": len(text), "loop_bodies": loops}


_CALLS = re.compile(r"\b(body|condition|to_apply|true_computation|false_computation)=%?([\w.\-]+)"
                    r"|branch_computations=\{([^}]*)\}")
_NAME = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+) = ")


def loop_of_ops(text: str) -> dict:
    """{instruction name: the innermost while-loop body it runs in, or "" outside every loop} for the
    instructions of a compiled program's HLO text that the entry computation reaches through while
    loops (body and condition), calls and conditionals (not into fused computations: a fusion is one
    instruction). What a trace's ``hlo_op`` names, attributed to a loop (``time_by_loop``)."""
    comps = _computations(text)
    entry = re.search(r"^ENTRY %?(\S+)", text, re.M)
    loop_of, todo, seen = {}, [(entry.group(1), "")] if entry else [], set()
    while todo:
        comp, loop = todo.pop()
        if comp in seen or comp not in comps:
            continue
        seen.add(comp)
        for line in comps[comp]:
            m = _NAME.match(line)
            if m:
                loop_of[m.group(1)] = loop
            calls = _CALLS.findall(line)
            is_while = _opcode(line) == "while"
            inner = next((name for kind, name, _ in calls if kind == "body"), loop) if is_while else loop
            for _, name, branches in calls:
                for callee in ([name] if name else [b.strip().lstrip("%") for b in branches.split(",")]):
                    todo.append((callee, inner))
    return loop_of


def _kernel_name(instruction: str) -> str:
    """The kernel name XLA:GPU gives a fusion: its instruction name with every character other than
    letters, digits and ``_`` made ``_`` (``llvm_ir::SanitizeFunctionName``), e.g. loop_add_fusion.2 ->
    loop_add_fusion_2."""
    return re.sub(r"[^A-Za-z0-9_]", "_", instruction)


def time_by_loop(by_hlo_op: dict, loop_of: dict, kernel_us: float, by_hlo_op_kernel: dict = None) -> list:
    """Device kernel time per while-loop body, largest first: [{"loop", "us", "kernels" (events),
    "share" of ``kernel_us``}]; kernels outside every loop count as loop "(outside loops)", those the
    program's instructions do not name as "(unattributed)". ``by_hlo_op``: ``device_trace.summary``'s
    {hlo_op: {"count", "total_us"}}. A kernel replayed from a command buffer names the buffer
    (``command_buffer_N``, not an HLO instruction) as its op, so with ``by_hlo_op_kernel`` ({hlo_op:
    {kernel: {"count", "total_us"}}}) such a kernel goes to the loop of the fusion its name is
    (``_kernel_name``), and the buffer's other kernels (cuBLAS, cuSOLVER) to the loop that most of its
    named kernels' time runs in: one buffer replays the thunks of one computation."""
    loop_of_kernel = {_kernel_name(op): loop for op, loop in loop_of.items()}
    rows = {}

    def add(loop, t):
        key = "(unattributed)" if loop is None else loop[:60] or "(outside loops)"
        row = rows.setdefault(key, {"loop": key, "us": 0.0, "kernels": 0})
        row["us"] += t["total_us"]
        row["kernels"] += t["count"]

    for op, t in by_hlo_op.items():
        kernels = (by_hlo_op_kernel or {}).get(op)
        if op in loop_of or not kernels:
            add(loop_of.get(op), t)
            continue
        named = {}
        for name, k in kernels.items():
            if name in loop_of_kernel:
                named[loop_of_kernel[name]] = named.get(loop_of_kernel[name], 0.0) + k["total_us"]
        rest = max(named, key=named.get) if named else None
        for name, k in kernels.items():
            add(loop_of_kernel.get(name, rest), k)
    for row in rows.values():
        row["share"] = row["us"] / kernel_us if kernel_us else None
    return sorted(rows.values(), key=lambda r: -r["us"])


def parse_case(s):
    """agent:L:E:K[:preset] (agent, lanes, envs per lane, K, the DDPG preset, default baselines), e.g.
    ddpg:800:16:1, lep:320:16:1, ppo:180:16:0, ddpg:80:16:101:lillicrap. Agent ddpg explores with
    Gaussian noise; ddpg.<noise> with another of ``exploration.NOISE_NAMES``, e.g. ddpg.param_noise."""
    parts = s.split(":")
    preset = parts.pop() if len(parts) == 5 else "baselines"
    agent, _, noise = parts[0].partition(".") if parts else ("", "", "")
    if (len(parts) != 4 or agent not in ("ddpg", "lep", "ppo") or not all(p.isdigit() for p in parts[1:])
            or preset not in ddpg.PRESET_NAMES or (noise and (agent != "ddpg" or noise not in NOISE_NAMES))):
        raise SystemExit(f"profile_iteration: --cases {s!r}: want agent:lanes:envs:K[:preset] with agent ddpg, "
                         f"ddpg.<noise> (noise one of {list(NOISE_NAMES)}), lep or ppo, whole numbers and a preset "
                         f"of {list(ddpg.PRESET_NAMES)}, e.g. ddpg:400:16:101 or ddpg.param_noise:300:16:1")
    return parts[0], int(parts[1]), int(parts[2]), int(parts[3]), preset


def derive(rows: list, cycles: int) -> list:
    """t_env and t_grad (ms) from the DDPG rows at K = 1 and K = 101 of the same (L, E, preset):
    chunk(K) - eval = cycles * (100 t_env + K t_grad); a K = 1 row alone bounds t_env from above."""
    by = {r["spec"]: r for r in rows}
    derived = []
    for spec, r in by.items():
        a, L, E, K, preset = parse_case(spec)
        if a.partition(".")[0] != "ddpg" or K != 1:
            continue
        r2 = by.get(f"{a}:{L}:{E}:101" + ("" if preset == "baselines" else f":{preset}"))
        per_cycle = (r["t_chunk_s"] - r["t_eval_s"]) / cycles
        d = {"agent": a, "L": L, "E": E, "preset": preset, "cycle_s_K1": per_cycle}
        if r2:
            t_grad = ((r2["t_chunk_s"] - r2["t_eval_s"]) / cycles - per_cycle) / 100
            d.update(t_grad_ms=1e3 * t_grad, t_env_ms=1e3 * (per_cycle - t_grad) / 100)
        else:
            d.update(t_env_ms_upper=1e3 * per_cycle / 100)
        derived.append(d)
    return derived


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="force")
    ap.add_argument("--cases", nargs="+", default=["ddpg:800:16:1", "ddpg:800:16:101", "ddpg:800:8:1",
                                                    "ddpg:1600:16:1", "lep:320:16:1", "ppo:180:16:0"])
    ap.add_argument("--cholesky", default="unrolled", choices=CHOLESKY_KINDS,
                    help="how the env traces MJX's small Cholesky factors (KukaEnv(cholesky=...)): written out, "
                         "as shipped, or MJX's own (cuSOLVER on a GPU)")
    ap.add_argument("--cycles", type=int, default=5, help="DDPG cycles per timed chunk")
    ap.add_argument("--replay", type=int, default=20_000, help="replay capacity per lane (transitions)")
    ap.add_argument("--replay-dtype", default="float32", choices=sorted(replay.DTYPES),
                    help="storage of the ring (the campaign presets' ddpg replay_dtype is float16)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--compile-threads", type=int, default=4)
    ap.add_argument("--time-budget-s", type=float, default=520)
    ap.add_argument("--compile-only", action="store_true", help="lower + compile, record the times, run nothing")
    ap.add_argument("--trace", action="store_true",
                    help="also run one chunk per case under jax.profiler and record the devices' busy fraction "
                         "and top kernels (device_trace.summary; use few --cycles: every kernel is an event)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    t_start = time.time()
    env = envs.make(args.task) if args.cholesky == "unrolled" else envs.KukaEnv(args.task, cholesky=args.cholesky)
    doc = {"meta": run_metadata(vars(args)), "device": str(jax.devices()[0]),
           "device_kind": jax.devices()[0].device_kind, "rows": []}
    out = Path(args.out)

    def save():  # after each case, so a run cut short keeps its rows and what they solve for
        doc["derived"] = derive(doc["rows"], args.cycles)
        atomic_write_text(out, json.dumps(doc, indent=1, default=str))

    cases = []
    for spec in args.cases:
        a, L, E, K, preset = parse_case(spec)
        kw = dict(num_envs=E, replay=args.replay, replay_dtype=args.replay_dtype, eval_episodes=1, lep_h=25,
                  preset=preset)
        if a == "ppo":
            c = TrainCase("ppo", None, L, env, num_envs=E, eval_episodes=1)
        else:
            agent, _, noise = a.partition(".")
            c = TrainCase(agent, (noise or "gaussian") if agent == "ddpg" else None, L, env, train_steps=K,
                          ddpg_cycles=args.cycles, **kw)
        c.spec = spec
        t0 = time.perf_counter()
        c.lower()
        c.lower_s = time.perf_counter() - t0
        print(f"lowered {spec} in {c.lower_s:.1f} s", flush=True)
        cases.append(c)

    def compile_case(c):
        t0 = time.perf_counter()
        for what in ("chunk", "init", "eval"):
            c.compile_one(what)
        c.compile_wall_s = time.perf_counter() - t0
        return c

    with concurrent.futures.ThreadPoolExecutor(args.compile_threads) as pool:
        for c in pool.map(compile_case, cases):
            print(f"compiled {c.spec}: {c.compile_s}", flush=True)
    doc["compile_done_s"] = time.time() - t_start
    doc["compile"] = {c.spec: dict(c.compile_s, lower=c.lower_s, wall=c.compile_wall_s) for c in cases}
    doc["kernels"] = {c.spec: kernel_counts(c.compiled["chunk"]) for c in cases}  # what the backend compiled
    save()
    for spec, k in doc["kernels"].items():
        print(f"{spec}: kernels per loop body " + ", ".join(f"{b['kernels']}" for b in k.get("loop_bodies", [])), flush=True)
    if args.compile_only:
        return
    for c in cases:
        if time.time() - t_start > args.time_budget_s:
            print(f"budget: skipping {c.spec}", flush=True)
            continue
        row = c.run(args.repeats)
        row.update(spec=c.spec, lower_s=c.lower_s, compile_wall_s=c.compile_wall_s)
        if args.trace:
            with tempfile.TemporaryDirectory() as d:
                row["trace_chunk_s"] = c.trace_chunk(d)
                row["device_trace"] = device_trace.summary(d)
                row["device_trace"].pop("trace")
            t = row["device_trace"]
            if t.get("by_hlo_op"):
                loop_of = loop_of_ops(c.compiled["chunk"].as_text())
                t["by_loop"] = time_by_loop(t["by_hlo_op"], loop_of, t["kernel_us"], t.get("by_hlo_op_kernel"))
                for r in t["by_loop"][:6]:
                    print(f"{c.spec}: loop {r['loop']}: {r['us'] / 1e3:.1f} ms of kernels ({r['share']:.0%}), "
                          f"{r['kernels']} kernels", flush=True)
            if t.get("busy_fraction") is not None:
                print(f"{c.spec}: traced chunk {row['trace_chunk_s']:.3f} s, devices busy {t['busy_fraction']:.0%}, "
                      f"{t['kernels']} kernels ({t['kernels'] / c.n_cycles:,.0f} per cycle)", flush=True)
            else:
                print(f"{c.spec}: the trace holds no device events (XLA:CPU records none)", flush=True)
        doc["rows"].append(row)
        save()
        print(f"{c.spec}: chunk {row['t_chunk_s']:.3f} s, eval {row['t_eval_s']:.3f} s, "
              f"{row['train_steps_per_s']:,.0f} env-steps/s", flush=True)
        del c.compiled
    doc["total_s"] = time.time() - t_start
    save()
    print(json.dumps(doc["derived"], indent=1))


if __name__ == "__main__":
    main()
