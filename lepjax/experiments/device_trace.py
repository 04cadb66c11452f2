"""What a ``jax.profiler`` trace says a GPU did (issue 14, part 3: where a training iteration's time
goes): busy time, kernels and memory copies, by name and by HLO op (``summary``).
``experiments/bench/profile_iteration.py --trace`` writes one per case and attributes the kernel time to
the while-loop bodies of the compiled program."""
import gzip
import json
import math
from pathlib import Path


def _busy_us(intervals) -> float:
    """Length of the union of ``intervals`` [(start, end)] (us): the time something ran."""
    busy, end = 0.0, -math.inf
    for a, b in sorted(intervals):
        if b > end:
            busy += b - max(a, end)
            end = b
    return busy


def summary(trace_dir, top: int = 25) -> dict:
    """What a perfetto trace under ``trace_dir`` (``jax.profiler.trace(..., create_perfetto_trace=True)``)
    says the devices did: per device process ("/device:..."), its events' span and busy time (the union
    of their intervals, us), the busy fraction (the rest is the device waiting for the host: launches,
    while-loop conditions read back, host syncs), memory copies apart (by name in ``copies_by_name``),
    and the ``top`` kernel names by total time (count, total and mean us, the HLO op and module where
    the trace names them; all of them by HLO op in ``by_hlo_op``: {instruction: {"count", "total_us"}},
    and by HLO op and kernel name in ``by_hlo_op_kernel``: {instruction: {kernel: {"count",
    "total_us"}}}, which names the fusions that a command buffer replays).
    ``{"device_processes": []}`` where the trace holds no device events (XLA:CPU records none). Tracing
    slows each launch, so the busy fraction is a lower bound: compare the traced chunk's wall with an
    untraced one (``profile_iteration.py --trace`` records both)."""
    paths = sorted(Path(trace_dir).rglob("*.trace.json.gz"))
    if not paths:
        raise ValueError(f"device_trace: no *.trace.json.gz under {trace_dir}; trace with create_perfetto_trace=True")
    with gzip.open(paths[-1], "rt") as f:
        doc = json.load(f)
    events = doc["traceEvents"] if isinstance(doc, dict) else doc
    procs = {e["pid"]: e.get("args", {}).get("name", "") for e in events
             if e.get("ph") == "M" and e.get("name") == "process_name"}
    devices = {pid for pid, name in procs.items() if name.startswith("/device:")}
    runs = [e for e in events if e.get("ph") == "X" and e.get("pid") in devices and "dur" in e]
    out = {"trace": str(paths[-1]), "device_processes": sorted(procs[p] for p in devices), "events": len(runs)}
    if not runs:
        return out
    is_copy = lambda e: "memcpy" in e["name"].lower() or "memset" in e["name"].lower()  # noqa: E731
    kernels = [e for e in runs if not is_copy(e)]
    copies = [e for e in runs if is_copy(e)]
    span = max(e["ts"] + e["dur"] for e in runs) - min(e["ts"] for e in runs)
    busy = _busy_us([(e["ts"], e["ts"] + e["dur"]) for e in runs])
    by, by_op, by_op_kernel = {}, {}, {}
    for e in kernels:
        args = e.get("args", {})
        row = by.setdefault(e["name"], {"name": e["name"], "count": 0, "total_us": 0.0,
                                        "hlo_op": args.get("hlo_op"), "hlo_module": args.get("hlo_module")})
        op = [by_op.setdefault(args["hlo_op"], {"count": 0, "total_us": 0.0}),
              by_op_kernel.setdefault(args["hlo_op"], {}).setdefault(e["name"], {"count": 0, "total_us": 0.0})
              ] if args.get("hlo_op") else []
        for r in [row, *op]:
            r["count"] += 1
            r["total_us"] += float(e["dur"])
    by_copy = {}  # memcpy D2H (a while loop's condition read back: a host sync), D2D, memset
    for e in copies:
        r = by_copy.setdefault(e["name"], {"count": 0, "total_us": 0.0})
        r["count"] += 1
        r["total_us"] += float(e["dur"])
    rows = sorted((dict(r, mean_us=r["total_us"] / r["count"]) for r in by.values()), key=lambda r: -r["total_us"])
    out.update(span_us=span, busy_us=busy, busy_fraction=busy / span if span > 0 else None,
               kernels=len(kernels), kernel_us=sum(float(e["dur"]) for e in kernels), kernel_names=len(rows),
               copies=len(copies), copy_us=sum(float(e["dur"]) for e in copies), copies_by_name=by_copy,
               top=rows[:top], by_hlo_op=by_op, by_hlo_op_kernel=by_op_kernel)
    return out


__all__ = ["summary"]
