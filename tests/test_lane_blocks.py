"""``max_lanes``: a group bigger than a program may hold runs as equal lane blocks one after the other
(each resumable), with the numbers of the single program; a program too big for the device is
refused before it starts. Tiny KUKA runs; a file of its own so that pytest-xdist runs it beside the
others."""
import json

import numpy as np
import pytest

from lepjax.experiments import compare

ONLY_GAUSS = dict(lep_h=(), ppo=False)  # one group


def test_lane_blocks_are_few_equal_and_cover_every_lane():
    assert compare.lane_blocks(5, 0) == [(0, 5)] and compare.lane_blocks(5, 5) == [(0, 5)]
    assert compare.lane_blocks(750, 300) == [(0, 250), (250, 500), (500, 750)]  # fig6 paper: 3 x 250
    assert compare.lane_blocks(3, 2) == [(0, 2), (2, 3)]
    for n, m in ((2250, 300), (91, 10), (7, 3)):
        blocks = compare.lane_blocks(n, m)
        size = blocks[0][1] - blocks[0][0]
        assert size <= m and len(blocks) == -(-n // m) and blocks[-1][1] == n
        assert all(b0[1] == b1[0] for b0, b1 in zip(blocks, blocks[1:]))
    assert compare.preset("fig6", "paper").max_lanes == compare.PAPER_MAX_LANES
    with pytest.raises(ValueError, match="max_lanes must be an int >= 0.*-1"):
        compare.preset("fig3", "tiny", max_lanes=-1)


def test_group_in_lane_blocks_equals_one_program_and_resumes(tmp_path):
    """max_lanes = 2 runs a 3-lane group as 2 blocks of 2 (the second padded with a copy of its first
    lane), one after the other, each resumable; every lane's curve and params are those of the one
    3-lane program up to float rounding (XLA's kernels depend on the lane count)."""
    kw = dict(lep_h=(), ppo=False, gaussian=(0.1, 0.2, 0.3), ou=())
    whole, blocked = tmp_path / "whole", tmp_path / "blocked"
    assert compare.run(compare.preset("fig3", "tiny", **kw), whole, verbose=False)["finished"]
    cfg = compare.preset("fig3", "tiny", max_lanes=2, **kw)
    # cut after 3 chunks: block 0 finished (2 chunks), block 1 after its first chunk
    assert not compare.run(cfg, blocked, max_chunks=3, verbose=False)["finished"]
    ck = blocked / "ckpt"
    assert (ck / "ddpg_gaussian.block0.done.npz").exists() and not (ck / "ddpg_gaussian.block0.npz").exists()
    assert json.loads((ck / "ddpg_gaussian.block1.json").read_text())["chunks_done"] == 1
    assert not (blocked / "groups" / "ddpg_gaussian.npz").exists()
    assert compare.run(cfg, blocked, verbose=False)["finished"]
    assert not list(ck.glob("ddpg_gaussian*"))
    ga, gb = compare.load_groups(whole)["ddpg_gaussian"], compare.load_groups(blocked)["ddpg_gaussian"]
    assert ga["curve"].shape == gb["curve"].shape == (3, 2)
    np.testing.assert_allclose(gb["curve"], ga["curve"], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(gb["blocks"], [[0, 2], [2, 3]])
    for k in ("lane_value", "lane_instance", "lane_seed"):
        np.testing.assert_array_equal(ga[k], gb[k])
    pa, pb = np.load(whole / "groups" / "ddpg_gaussian_params.npz"), np.load(blocked / "groups" / "ddpg_gaussian_params.npz")
    assert pa.files == pb.files
    for k in pa.files:
        if pa[k].dtype.kind in "fc":
            np.testing.assert_allclose(pb[k], pa[k], rtol=1e-4, atol=1e-5)
        else:
            np.testing.assert_array_equal(pb[k], pa[k])
    assert not np.array_equal(gb["curve"][0], gb["curve"][2])  # the lanes differ (sigma)


def test_a_program_too_big_for_the_device_is_refused_before_it_starts(tmp_path, monkeypatch):
    monkeypatch.setattr(compare, "_device_memory_limit", lambda: 2**14)  # a 16 KiB device (the tiny state is larger)
    cfg = compare.preset("fig3", "tiny", **ONLY_GAUSS)
    with pytest.raises(ValueError, match=r"ddpg_gaussian \(1 lanes.*GiB device limit; set max_lanes <= 1"):
        compare.run_group(cfg, tmp_path, "ddpg_gaussian", verbose=False)
    assert not (tmp_path / "ckpt").exists()
