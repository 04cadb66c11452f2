"""The campaign's scheduling (issue 14): how many units run side by side, what the budget lets start,
``--only``'s order, and the CPU's one-compilation-at-a-time queue. Most fake the training, so they take
seconds; the GPU path runs the ``tiny`` preset (the end-to-end runs: test_campaign.py)."""
import time
from pathlib import Path

import pytest

from lepjax.experiments import campaign, configs
from lepjax.runtime import records

TINY3 = configs.preset("tiny", figures=("fig3",))


def test_parallel_units_default_and_its_override(monkeypatch):
    monkeypatch.setenv("LEPJAX_PARALLEL_UNITS", "3")
    assert campaign.default_parallel_units() == 3
    monkeypatch.setenv("LEPJAX_PARALLEL_UNITS", "0")
    with pytest.raises(ValueError, match="LEPJAX_PARALLEL_UNITS='0': give a positive int"):
        campaign.default_parallel_units()
    monkeypatch.delenv("LEPJAX_PARALLEL_UNITS")
    from lepjax._config import usable_cores

    assert campaign.default_parallel_units() == usable_cores()  # the CPU: one unit per core
    monkeypatch.setattr(campaign.jax, "default_backend", lambda: "gpu")
    assert campaign.default_parallel_units() == 1  # a GPU: one unit's lanes fill it
    with pytest.raises(ValueError, match="parallel must be a positive int"):
        campaign.run("/nonexistent-never-created", TINY3, parallel=0)


def test_budget_leaves_units_for_a_later_call(tmp_path):
    out = campaign.run(tmp_path, TINY3, budget_s=1.0, verbose=False)
    assert out["ran"] == [] and set(out["skipped_budget"]) == {"fig3-noise", "fig3-ppo"}
    assert [u.name for u in campaign.plan(TINY3)] == ["fig3-ppo", "fig3-lep1", "fig3-lep1_ddpg", "fig3-noise"]


def test_beside_a_unit_in_flight_a_unit_starts_only_if_both_fit_the_budget_one_after_another(tmp_path, monkeypatch):
    """Units side by side (``parallel``) may be serialised by a GPU: with a budget that fits the second
    ready unit alone but not after the first, it waits until the first has finished."""
    import threading

    by = {u.name: u for u in campaign.plan(TINY3)}
    first, second = by["fig3-ppo"], by["fig3-noise"]  # both ready at once, in this plan order
    budget = (max(first.est_s, second.est_s) + 2 * second.est_s) / 2
    assert max(first.est_s, second.est_s) + 5 < budget < 2 * second.est_s - 5  # alone each fits, the two not
    spans = {}

    def fake_prepare(config, u, root, shapes_only=False):
        if threading.current_thread().name.startswith("lepjax-unit-"):  # the unit's own run
            t0 = time.time()
            time.sleep(1.0)
            spans[u.name] = (t0, time.time())
        raise RuntimeError("no training in this test")

    monkeypatch.setattr(campaign.U, "prepare_train", fake_prepare)
    out = campaign.run(tmp_path, TINY3, budget_s=budget, parallel=2, only=[first.name, second.name],
                       stop_on_error=False, verbose=False)
    assert out["skipped_budget"] == [second.name] and sorted(out["failed"]) == sorted([first.name, second.name])
    assert spans[second.name][0] >= spans[first.name][1]  # one after the other
    out = campaign.run(tmp_path / "big", TINY3, budget_s=10 * budget, parallel=2, only=[first.name, second.name],
                       stop_on_error=False, verbose=False)
    assert out["skipped_budget"] == [] and spans[second.name][0] < spans[first.name][1]  # side by side


def test_the_gpu_path_trains_two_units_side_by_side_within_a_budget(tmp_path, monkeypatch):
    """On a GPU (here the backend's name only) units side by side are not serial: each compiles on its
    own and trains in its own thread (``LEPJAX_PARALLEL_UNITS=2``; on one H100 a pair trained at half
    speed each, docs/campaign.md, but the path must stay sound), and with a budget that fits the pair
    the campaign runs to the end."""
    monkeypatch.setattr(campaign.jax, "default_backend", lambda: "gpu")
    out = campaign.run(tmp_path, TINY3, parallel=2, budget_s=10_000, verbose=False)
    assert out["done"] and not out["failed"] and out["parallel"] == 2
    span = {n: (r["start_unix_s"], r["end_unix_s"]) for n in ("fig3-ppo", "fig3-noise")
            for r in [records.read_record(tmp_path / "units", n)]}
    assert span["fig3-noise"][0] < span["fig3-ppo"][1] and span["fig3-ppo"][0] < span["fig3-noise"][1]  # overlapped


def test_only_runs_its_units_in_the_order_given(tmp_path, monkeypatch):
    """``--only B A`` tries B first (a device call starts with the units whose programs its cache holds);
    a name that is no unit is refused with one line before anything runs."""
    import types

    order = []

    def fake_run(config, unit, units_root, **kw):
        order.append(unit.name)
        records.write_json(Path(units_root) / unit.name / "record.json", {"unit": unit.name, "wall_s": 0.0})
        return {"wall_s": 0.0}

    monkeypatch.setattr(campaign.U, "prepare_train", lambda *a, **k: types.SimpleNamespace(init=types.SimpleNamespace(n_devices=2)))
    monkeypatch.setattr(campaign.U, "run", fake_run)
    with pytest.raises(ValueError, match="--only fig3-nosie: no such unit"):
        campaign.run(tmp_path, TINY3, only=["fig3-nosie"], verbose=False, parallel=1)
    assert order == []
    out = campaign.run(tmp_path, TINY3, only=["fig3-noise", "fig3-ppo"], verbose=False, parallel=1)
    assert order == ["fig3-noise", "fig3-ppo"] and out["ran"] == ["fig3-ppo", "fig3-noise"]  # ran: plan order


def test_on_a_cpu_programs_compile_one_at_a_time_in_plan_order(tmp_path, monkeypatch):
    """Two units side by side on a CPU, fig 3: PPO's programs compile first, then (ahead of LEP1)
    DDPG + LEP1's, which come before the noise unit in plan order, then the noise unit's; never two
    at once, and the main thread waits without spinning."""
    import threading
    import types

    events, lock, running = [], threading.Lock(), []

    def note(what):
        with lock:
            events.append(what)

    class Lowered:
        def __init__(self, key):
            self.key = key

        def compile(self, compiler_options=None):
            with lock:
                running.append(self.key)
                assert len(running) == 1, f"{running} compile at once"
            time.sleep(0.05 if self.key[-1] == "init" else 0.4)
            with lock:
                running.remove(self.key)
            note(self.key)
            return lambda *a: None

    def fake_prepare(config, unit, units_root, shapes_only=False):
        specs = [((unit.name, p), lambda p=p: Lowered((unit.name, p))) for p in ("init", "chunk")]
        return types.SimpleNamespace(init=types.SimpleNamespace(n_devices=1), lower_specs=lambda: specs)

    def fake_run(config, unit, units_root, registry=None, prepared=None, **kw):
        for key, lower in (prepared.lower_specs() if prepared is not None else []):
            registry.get(key, lower)
        note(("start", unit.name))
        records.write_json(Path(units_root) / unit.name / "record.json", {"unit": unit.name, "wall_s": 0.0})
        return {"wall_s": 0.0}

    looks, is_done = [0], campaign.records.is_done

    def counted_is_done(*a):
        looks[0] += 1
        return is_done(*a)

    monkeypatch.setattr(campaign.U, "prepare_train", fake_prepare)
    monkeypatch.setattr(campaign.U, "run", fake_run)
    monkeypatch.setattr(campaign.records, "is_done", counted_is_done)
    out = campaign.run(tmp_path, TINY3, verbose=False, parallel=2)
    assert out["done"] and out["ran"] == [u.name for u in campaign.plan(TINY3)]
    compiled = [e for e in events if e[0] != "start"]
    assert compiled == [(n, p) for n in ("fig3-ppo", "fig3-lep1_ddpg", "fig3-noise") for p in ("init", "chunk")]
    assert events.index(("start", "fig3-lep1_ddpg")) > events.index(("fig3-lep1_ddpg", "chunk"))
    assert looks[0] < 400, f"{looks[0]} looks at the units' records in a few seconds"
