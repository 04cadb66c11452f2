"""A campaign: an experiment (``CampaignConfig``) cut into units that each fit one short GPU command.

  cfg = configs.preset("paper")
  for u in campaign.plan(cfg): print(u.name, u.deps, len(u.lanes), u.est_s)
  campaign.status("experiments/results/paper", cfg)     # done / pending / running / failed, per unit
  campaign.run("experiments/results/paper", cfg, budget_s=540)   # the pending units whose inputs exist

The plan (``plan``). Everything that can start at the same time trains in one program, across
figures, in the fewest dependent stages:

  ppo         PPO on every figure's instances and on the pipeline's task-1 instances
  noise       DDPG with action noise (Gaussian, OU: the paper's) on every figure's instances
  lep1        the pipeline's PPO policies -> trajectories -> LEP1, one per h             (after ppo)
  lep1_ddpg   DDPG + LEP1 on figs 3-5 and on the pipeline's task-2 / task-3 instances    (after lep1)
  lep2        the pipeline's DDPG + LEP1 policies -> trajectories -> LEP2, one per h     (after lep1_ddpg)
  lep2_ddpg   DDPG + LEP2 on fig 6                                                       (after lep2)

The units of the pipeline's chain come first in the plan (``run`` takes the ready units in plan
order), the independent ones after them. These hold the *base* lanes: seed 0 of the paper's methods, and the pipeline. Other seeds and the
methods beyond the paper go to units of their own (``more_noise``, ``param_noise``, ``more_ppo``,
``more_lep``, ``lillicrap_noise``, ``lillicrap_lep``), so ``paper3``'s plan contains ``paper``'s units
unchanged and a results folder holds both. A pool of lanes bigger than a unit may be (memory:
``unit_memory_gib``; time: ``configs.UNIT_MINUTES`` by ``costs.estimate_s``; or ``unit_lanes``) is cut into
equal units ``name.0``, ``name.1``, ... The first run in a results folder records that split
(``unit_parts``, ``frozen``), so later refits of the cost model never re-cut a folder's units;
``replan`` re-cuts the pools none of whose units has run yet.

The results folder: ``units/<name>/`` (one per finished unit: ``record.json`` with its digest, inputs,
timings, device and commit, plus its small outputs), ``claims/`` (the units being run, one worker
each), ``failed/<name>.json`` (the last failure), ``campaign.json`` (the configs seen). A unit whose
folder exists is done; one whose digest differs from the plan's was made with another config, and
the campaign refuses to mix them.
"""
import dataclasses
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path

import jax

from lepjax import validation as V
from lepjax.experiments import configs as K
from lepjax.experiments import costs
from lepjax.experiments import units as U
from lepjax.experiments.campaign_plan import (config_key, config_from_dict, frozen, note_config, plan,
                                              recorded_configs, resolve_config)
from lepjax.runtime import claims, records
from lepjax.runtime.programs import COMPILE_WORKERS, Registry, compiler_options

AHEAD = 2
"""Train units set up and compiled in the background while one runs (ours: two keep XLA busy on a
2-core CPU through a short LEP unit, and cost a GPU host nothing)."""

# --------------------------------------------------------------------------- the results folder

def folders(results):
    """The campaign's folders in ``results``: (units, claims, failed)."""
    r = Path(results)
    return r / "units", r / "claims", r / "failed"


def check_folder(results, config: K.CampaignConfig, units=None) -> None:
    """ValueError if a finished unit in ``results`` was made with another config than the plan's."""
    units_root, _, _ = folders(results)
    for u in units if units is not None else plan(config):
        if records.is_done(units_root, u.name):
            rec = records.read_record(units_root, u.name)
            if rec.get("digest") != u.digest:
                raise ValueError(
                    f"campaign: {units_root / u.name} was made with another config (digest {rec.get('digest')}, "
                    f"this plan's {u.digest}); use another results folder, or delete that unit to redo it")


def status(results, config: K.CampaignConfig) -> list:
    """One row per planned unit: name, kind, program, lanes, deps, est_s, state ("done", "running",
    "ready", "waiting" for its inputs, "failed" last time and ready again), and the record's wall time."""
    units = plan(config)
    units_root, claims_dir, failed_dir = folders(results)
    live = claims.active(claims_dir)
    done = {u.name for u in units if records.is_done(units_root, u.name)}
    rows = []
    for u in units:
        row = {"name": u.name, "kind": u.kind, "program": u.program, "lanes": len(u.lanes), "deps": list(u.deps),
               "est_s": u.est_s, "digest": u.digest}
        if u.name in done:
            rec = records.read_record(units_root, u.name)
            row.update(state="done" if rec.get("digest") == u.digest else "other config", wall_s=rec.get("wall_s"),
                       device=rec.get("device"), git_commit=rec.get("git_commit"))
        elif u.name in live:
            row.update(state="running", worker=live[u.name]["worker"])
        elif all(d in done for d in u.deps):
            row["state"] = "failed" if (failed_dir / f"{u.name}.json").exists() else "ready"
        else:
            row["state"] = "waiting"
        rows.append(row)
    return rows


def status_table(rows) -> str:
    lines = ["| unit | kind | lanes | after | est. H100 min | state | wall s | device |",
             "|---|---|---:|---|---:|---|---:|---|"]
    for r in rows:
        wall = f"{r['wall_s']:.0f}" if r.get("wall_s") else ""
        lines.append(f"| {r['name']} | {r['kind']}:{r['program']} | {r['lanes'] or ''} | {', '.join(r['deps'])} | "
                     f"{r['est_s'] / 60:.1f} | {r['state']} | {wall} | {r.get('device', '')} |")
    done = sum(r["state"] == "done" for r in rows)
    total = sum(r["est_s"] for r in rows) / 60
    left = sum(r["est_s"] for r in rows if r["state"] != "done") / 60
    return "\n".join(lines) + (f"\n\n{done} of {len(rows)} units done; estimated {total:.0f} H100 minutes in all, "
                               f"{left:.0f} of them left\n")


def replan(results, config: K.CampaignConfig) -> dict:
    """Cut again, by the cost model as it is now, each pool of ``config``'s lanes none of whose units
    is done or running in ``results``, and record the new split in ``results/campaign.json`` for every
    config there that records the pool. A pool with a unit done or running keeps its split, and so its
    units' names and digests. For a refit of ``costs.GPU_COST`` that changes how pools not yet run should
    be cut (``frozen`` keeps a folder's split otherwise). Returns {pool: (units before, units now)} of the
    pools whose count changed."""
    path = Path(results) / "campaign.json"
    if not path.exists():
        raise ValueError(f"campaign: {results} holds no campaign (no campaign.json); nothing to replan")
    old, pools = frozen(results, config), {}
    plan(old, pools=pools)
    units_root, claims_dir, _ = folders(results)
    live = claims.active(claims_dir)
    started = {key for key, names in pools.items() if any(records.is_done(units_root, n) or n in live for n in names)}
    before = {key: int(k) for key, k in (p.rsplit("=", 1) for p in old.unit_parts)}
    now = {}
    plan(dataclasses.replace(old, unit_parts=tuple(f"{k}={v}" for k, v in before.items() if k in started)), now)
    changed = {key: (before[key], now[key]) for key in before if key in now and now[key] != before[key]}
    if changed:
        doc = records.read_json(path, "campaign record")
        for entry in doc["configs"].values():
            entry["unit_parts"] = [f"{k}={now[k]}" if k in changed else f"{k}={v}"
                                   for k, v in (p.rsplit("=", 1) for p in entry.get("unit_parts") or ())]
        records.write_json(path, doc)
    return changed


def default_parallel_units() -> int:
    """Units trained at the same time by default: on a CPU one per usable core (an XLA:CPU training
    program keeps about one core busy; BENCHMARKS.md "The main command"), on a GPU 1 (a unit's lanes
    fill it); ``LEPJAX_PARALLEL_UNITS`` (a positive int) sets the number."""
    import os  # noqa: PLC0415

    text = os.environ.get("LEPJAX_PARALLEL_UNITS", "").strip()
    if text:
        if not text.isdigit() or int(text) < 1:
            raise ValueError(f"LEPJAX_PARALLEL_UNITS={text!r}: give a positive int (units trained at once)")
        return int(text)
    if jax.default_backend() != "cpu":
        return 1
    from lepjax._config import usable_cores  # noqa: PLC0415

    return usable_cores()


SIGNAL_POLL_S = 0.5
"""How often a waiting main thread wakes (ours): Ctrl-C's SIGINT may reach another thread (a compiling
or training one), and the main thread raises KeyboardInterrupt only once it runs Python again."""


def _started(fn, thread: str = None) -> Future:
    """``fn()``'s result or exception as a Future: called here (``thread`` None; KeyboardInterrupt is
    raised, not kept) or in a daemon thread named ``thread`` (an interrupted command exits without it)."""
    fut = Future()

    def call():
        try:
            fut.set_result(fn())
        except (BaseException if thread else Exception) as e:  # noqa: BLE001  (handed to the caller)
            fut.set_exception(e)

    if thread is None:
        call()
    else:
        threading.Thread(target=call, name=thread, daemon=True).start()
    return fut


def budget_estimate_s(unit, registry: Registry) -> float:
    """The estimate a budget holds ``unit`` to: its plan estimate, less its compilation
    (``costs.compile_s``) when its programs are compiled already (ahead, while another unit trained)."""
    if unit.kind == "train" and all(registry.compiled(k) for k in U.program_keys(unit)):
        return unit.est_s - costs.compile_s(unit.program)
    return unit.est_s


def run(results, config: K.CampaignConfig, *, budget_s: float = None, worker: str = None, only=None,
        max_units: int = None, progress=None, verbose: bool = True, stop_on_error: bool = True,
        parallel: int = None) -> dict:
    """Run the ready units of ``config`` in plan order, each claimed by this worker (other workers
    sharing ``results`` skip it), until none is ready or the next one's estimate exceeds what is left
    of ``budget_s`` (None: no budget; beside k units in flight a unit starts only if k + 1 times its
    estimate fits what is left). ``only``: unit names to restrict to, tried in
    that order (a unit still waits for its inputs); ``max_units``: at most that
    many; ``parallel``: units trained at the same time, each in its own thread (default
    ``default_parallel_units()``; 1 runs them one by one in this thread). The next ready train units
    are compiled in the background while units run. ``progress``: a ``lepjax.runtime.progress.Progress``
    (compilations, training bars, unit lines); without it ``verbose`` prints the unit lines only.
    On KeyboardInterrupt the units running in threads stop at their next chunk, leaving nothing, and
    their claims are freed at once (the ``lepjax`` command then exits without waiting for them).
    Returns {"ran": [...] (in plan order), "skipped_budget": [...], "failed": [...], "done": bool (every
    unit of the plan is done), "seconds", "parallel"}."""
    t_start = time.time()
    parallel = default_parallel_units() if parallel is None else V.positive_int("campaign.run", "parallel", parallel)
    worker = worker or claims.worker_id()
    config = frozen(results, config)
    units = plan(config)
    by_name = {u.name: u for u in units}
    unknown = [n for n in (only or []) if n not in by_name]
    if unknown:
        raise ValueError(f"campaign: --only {' '.join(unknown)}: no such unit; `lepjax campaign plan` lists them")
    units_root, claims_dir, failed_dir = folders(results)
    check_folder(results, config, units)
    Path(results).mkdir(parents=True, exist_ok=True)
    note_config(results, config)
    opts = compiler_options(jax.default_backend(), config.cpu_fast_compile)
    # On a CPU the units' compilations and trainings share its cores: programs compile one at a time,
    # those of the units starting first (in plan order: the pipeline's chain first), then those compiled
    # ahead (``Registry(serial=True)``; BENCHMARKS.md "The main command"). On a GPU the host compiles
    # beside it, a compiler per unit.
    serial = parallel > 1 and jax.default_backend() == "cpu"
    registry = Registry(opts, workers=max(COMPILE_WORKERS, parallel), progress=progress, serial=serial)
    prepared, lock, say_lock, stop = {}, threading.Lock(), threading.Lock(), threading.Event()
    ran, skipped, failed, errors = [], [], [], []
    wanted = units if only is None else sorted((u for u in units if u.name in set(only)),
                                               key=lambda u: list(only).index(u.name))  # in the order asked

    def say(text):
        if progress is not None:
            progress.note(text)
        elif verbose:
            with say_lock:  # whole lines from units side by side
                print(text, flush=True)

    def ready(u):
        return not records.is_done(units_root, u.name) and all(records.is_done(units_root, d) for d in u.deps)

    def left():
        return None if budget_s is None else budget_s - (time.time() - t_start)

    def free_train_units():
        live = claims.active(claims_dir)
        return [u for u in wanted if u.kind == "train" and u.name not in prepared and u.name not in live
                and not records.is_done(units_root, u.name)]

    def queue(u, ahead: bool) -> bool:
        """Set up ``u`` (untrained LEPs of the right sizes stand in for LEPs still to come) and queue its
        programs; False if it cannot be set up yet (it is set up again when it runs, where the error
        surfaces)."""
        try:
            prepared[u.name] = U.prepare_train(config, u, units_root, shapes_only=not ready(u))
        except Exception:  # noqa: BLE001
            return False
        if prepared[u.name].init.n_devices == 1:
            registry.precompile(prepared[u.name].lower_specs(), ahead=ahead)
        return True

    def prepare_ahead(n: int = max(AHEAD, parallel)):
        """Set up and compile, in the background, the next ``n`` train units that no one holds: ready
        ones first, then LEP units whose LEPs are still to come (their shapes are known: ``shapes_only``)."""
        with lock:
            free = free_train_units()
            ahead = [u for u in free if ready(u)] + [u for u in free if not ready(u) and u.program == "lep"]
            for u in ahead[:max(0, n - sum(1 for p in prepared.values() if p is not None))]:
                if not queue(u, ahead=True):
                    return

    def queue_waiting_before(u):
        """serial: queue the programs of the LEP train units before ``u`` in plan order that wait for
        their inputs, so they compile before ``u``'s (the pipeline's chain first)."""
        with lock:
            for x in free_train_units():
                if x is u or wanted.index(x) > wanted.index(u):
                    break
                if x.program == "lep" and not ready(x):
                    queue(x, ahead=False)

    def set_up(u, tolerant: bool = False):
        """Train unit ``u``'s ``TrainProgram``, its programs queued for compilation. ``tolerant``: None
        if it cannot be set up (``run_unit`` then tries again, where the error is recorded)."""
        with lock:
            tp = prepared.get(u.name)
        if tp is None or u.program == "lep":  # the real LEPs now (the programs compiled ahead serve)
            try:
                tp = U.prepare_train(config, u, units_root)
            except Exception:  # noqa: BLE001
                if tolerant:
                    return None
                raise
        if tp.init.n_devices == 1:
            registry.precompile(tp.lower_specs())
        return tp

    def run_unit(u, held, tp=None):
        """One claimed unit from start to finish (``tp``: its TrainProgram, set up already); returns its
        record (raises what it raised)."""
        with held:
            if records.is_done(units_root, u.name):  # finished while we looked
                return None
            records.clean_unit(units_root, u.name)
            say(f"[campaign] {u.name}: {u.kind}:{u.program}, {len(u.lanes)} lanes (est. {u.est_s / 60:.1f} H100 min)")
            try:
                if u.kind == "train" and tp is None:
                    tp = set_up(u)
                if not serial:  # (serial: the main thread queues them, in order)
                    prepare_ahead()
                return U.run(config, u, units_root, sources=[by_name[d] for d in u.deps if by_name[d].kind == "train"],
                             registry=registry, progress=progress, prepared=tp, verbose=False, worker=worker,
                             stop=stop)
            finally:
                with lock:
                    prepared.pop(u.name, None)

    def finish(u, fut):
        try:
            rec = fut.result()
        except KeyboardInterrupt:
            raise
        except Exception as e:  # noqa: BLE001  (recorded; the next call retries it)
            failed.append(u.name)
            records.write_json(failed_dir / f"{u.name}.json", {
                "unit": u.name, "worker": worker, "time": time.time(), "error": f"{type(e).__name__}: {e}",
                "traceback": "".join(traceback.format_exception(e))})
            say(f"[campaign] {u.name}: FAILED ({type(e).__name__}: {e})")
            errors.append(e)
            return
        if rec is not None:
            (failed_dir / f"{u.name}.json").unlink(missing_ok=True)
            ran.append(u.name)
            say(f"[campaign] {u.name}: done in {rec['wall_s']:.0f} s")

    inflight = {}  # unit name -> (unit, claim, Future)
    try:
        while not (errors and stop_on_error):
            started = False
            todo = [u for u in wanted if ready(u) and u.name not in failed and u.name not in ran
                    and u.name not in inflight]
            while todo and len(inflight) < parallel and (max_units is None or len(ran) + len(inflight) < max_units):
                # beside units in flight a unit must fit as though they all ran one after another
                # (a GPU serialises them: their estimates are for a unit alone)
                fits = [x for x in todo if left() is None or budget_estimate_s(x, registry) * (len(inflight) + 1) <= left()]
                skipped += [x.name for x in todo if x not in fits]
                if not fits:
                    break
                u = fits[0]
                todo.remove(u)
                held = None
                try:  # Ctrl-C from the claim until the unit is in ``inflight``: its claim is freed here
                    held = claims.claim(claims_dir, u.name, worker)
                    if held is None:  # another worker runs it
                        wanted = [x for x in wanted if x.name != u.name]
                        continue
                    started = True
                    if parallel == 1:  # here, one by one (``run_unit`` frees it)
                        finish(u, _started(lambda u=u, held=held: run_unit(u, held)))
                        break
                    tp = None
                    if serial and u.kind == "train":  # its programs and those before it, queued in plan order
                        queue_waiting_before(u)
                        tp = set_up(u, tolerant=True)
                    inflight[u.name] = (u, held, _started(lambda u=u, held=held, tp=tp: run_unit(u, held, tp),
                                                          f"lepjax-unit-{u.name}"))
                except BaseException:
                    if held is not None and u.name not in inflight:
                        held.release()
                    raise
            if serial and started:
                prepare_ahead()
            if not inflight:
                if started:  # one by one: look for the next ready unit
                    continue
                break
            wait([f for _, _, f in inflight.values()], timeout=SIGNAL_POLL_S, return_when=FIRST_COMPLETED)
            for name in [n for n, (_, _, f) in inflight.items() if f.done()]:
                u, _, fut = inflight.pop(name)
                finish(u, fut)
        for u, _, fut in inflight.values():  # after a failure: let the others finish
            while not wait([fut], timeout=SIGNAL_POLL_S).done:
                pass
            finish(u, fut)
        inflight = {}
    except KeyboardInterrupt:  # units in threads stop at their next chunk (U.Cancelled); free them now
        stop.set()
        registry.cancel()
        claims.release_all(claims_dir, worker)  # in flight, and one caught between claim() and ``held``
        raise
    if errors and stop_on_error:
        raise errors[0]
    order = {u.name: i for i, u in enumerate(units)}
    all_done = all(records.is_done(units_root, u.name) for u in units)
    return {"ran": sorted(ran, key=order.get), "skipped_budget": sorted(set(skipped)), "failed": failed,
            "done": all_done, "seconds": time.time() - t_start, "parallel": parallel}




__all__ = ["resolve_config", "frozen", "recorded_configs", "config_key", "config_from_dict", "note_config", "folders", "plan", "status", "status_table", "replan", "budget_estimate_s", "run", "check_folder", "default_parallel_units"]
