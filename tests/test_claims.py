"""Claims on a shared results folder (issue 14, ``lepjax/runtime/claims.py``): exclusive, expiring,
never written back after release, and freed by Ctrl-C at any point of claiming (the campaign end to end:
test_campaign.py)."""
import errno
import json
import os
import time

import pytest

from lepjax.experiments import campaign, configs
from lepjax.runtime import claims

TINY3 = configs.preset("tiny", figures=("fig3",))

def test_claims_are_exclusive_and_expire(tmp_path):
    a = claims.claim(tmp_path, "u", "worker-a")
    assert a is not None and claims.claim(tmp_path, "u", "worker-b") is None
    assert set(claims.active(tmp_path)) == {"u"}
    a._stop.set()  # a dead worker: no more heartbeats
    info = claims.read(tmp_path, "u")
    info["heartbeat"] = time.time() - 2 * claims.CLAIM_TTL_S
    (tmp_path / "u.json").write_text(json.dumps(info))
    b = claims.claim(tmp_path, "u", "worker-b")
    assert b is not None and claims.read(tmp_path, "u")["worker"] == "worker-b"
    (tmp_path / "w.json").write_text("")  # a claim its worker is still writing: not taken over
    assert claims.claim(tmp_path, "w", "worker-a") is None
    a.release()  # the dead worker's late release does not drop b's claim
    assert claims.read(tmp_path, "u")["worker"] == "worker-b"
    b.release()
    assert claims.read(tmp_path, "u") is None


def test_ctrl_c_while_claiming_leaves_no_claim(tmp_path, monkeypatch):
    """An interrupt after the claim file exists but before the Claim is handed back frees the file, and
    a heartbeat never brings back a freed claim (Ctrl-C's KeyboardInterrupt may come at any bytecode)."""
    monkeypatch.setattr(claims, "HEARTBEAT_S", 0.05)
    real = claims.Claim

    class InterruptedClaim(real):
        def __init__(self, path, info):
            super().__init__(path, info)  # the heartbeat runs from here
            raise KeyboardInterrupt

    monkeypatch.setattr(claims, "Claim", InterruptedClaim)
    with pytest.raises(KeyboardInterrupt):
        claims.claim(tmp_path / "a", "u", "worker-a")
    with pytest.raises(KeyboardInterrupt):
        campaign.run(tmp_path / "b", TINY3, verbose=False, parallel=2)
    time.sleep(0.3)  # several heartbeats
    assert not list((tmp_path / "a").glob("*.json")) and not list((tmp_path / "b" / "claims").glob("*.json"))
    monkeypatch.setattr(claims, "Claim", real)
    held = claims.claim(tmp_path / "a", "u", "worker-a")
    (tmp_path / "a" / "u.json").unlink()  # freed by someone else (or renamed away once expired)
    time.sleep(0.3)
    assert not (tmp_path / "a" / "u.json").exists()
    held.release()
    stalled = claims.claim(tmp_path / "a", "v", "worker-a")
    info = dict(stalled.info, worker="worker-b")  # worker-b took it over while worker-a's beats stalled
    (tmp_path / "a" / "v.json").write_text(json.dumps(info))
    time.sleep(0.3)
    assert claims.read(tmp_path / "a", "v")["worker"] == "worker-b"  # worker-a's beats leave it alone
    stalled.release()
    assert claims.read(tmp_path / "a", "v")["worker"] == "worker-b"


def test_ctrl_c_as_the_claim_file_appears_frees_it_and_never_another_workers(tmp_path, monkeypatch):
    """The interrupt the side-by-side Ctrl-C test once caught: KeyboardInterrupt right after the claim
    file is created (it had left an empty ``fig3-noise.json`` behind). Ours is freed; a claim of another
    worker the interrupt meets is kept; where hard links are refused, ``O_EXCL`` claims exclusively."""
    real_link = os.link

    def link_then_interrupt(src, dst):
        real_link(src, dst)
        raise KeyboardInterrupt

    monkeypatch.setattr(claims.os, "link", link_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        claims.claim(tmp_path, "u", "worker-a")
    assert not list(tmp_path.iterdir())  # neither the claim nor its written copy
    (tmp_path / "u.json").write_text(json.dumps({"worker": "worker-b", "heartbeat": time.time()}))

    def interrupt(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(claims.os, "link", interrupt)
    with pytest.raises(KeyboardInterrupt):
        claims.claim(tmp_path, "u", "worker-a")
    assert claims.read(tmp_path, "u")["worker"] == "worker-b" and [p.name for p in tmp_path.iterdir()] == ["u.json"]

    def refused(src, dst):
        raise PermissionError(errno.EPERM, "no hard links here")

    monkeypatch.setattr(claims.os, "link", refused)
    a = claims.claim(tmp_path, "v", "worker-a")
    assert a is not None and claims.claim(tmp_path, "v", "worker-b") is None
    assert claims.read(tmp_path, "v")["worker"] == "worker-a"
    a.release()
    assert claims.read(tmp_path, "v") is None


def test_a_released_claim_stays_released_and_release_all_frees_one_its_caller_lost(tmp_path, monkeypatch):
    """Heartbeats every 0.5 ms: none writes a claim back after its release (the claim's lock orders
    them). ``release_all`` frees the claims this process holds for one worker, also one whose ``Claim``
    never reached its caller (Ctrl-C between ``claim()`` and the assignment), and no other worker's."""
    monkeypatch.setattr(claims, "HEARTBEAT_S", 0.0005)
    for i in range(100):
        held = claims.claim(tmp_path, f"u{i}", "worker-a")
        time.sleep(0.001 * (i % 3))
        held.release()
    time.sleep(0.05)
    assert not list(tmp_path.glob("*.json"))
    claims.claim(tmp_path, "lost", "worker-a")  # the caller never binds it
    other = claims.claim(tmp_path, "kept", "worker-b")
    claims.release_all(tmp_path, "worker-a")
    time.sleep(0.05)
    assert [p.stem for p in tmp_path.glob("*.json")] == ["kept"]
    other.release()
    assert not list(tmp_path.glob("*.json"))
