"""``compare.run(merge=True)``: the DDPG action-noise groups, and the DDPG + LEP groups of an h grid,
each trained as one switch program, give every lane the numbers of its group trained alone (up to
float rounding). Tiny KUKA runs; a file of its own so that pytest-xdist runs it beside the others."""
import json

import numpy as np
import pytest

from lepjax.experiments import compare


def test_noise_groups_in_one_program_equal_each_group_alone(tmp_path):
    """run(merge=True) trains the Gaussian and OU groups as one switch program; every lane's curve and
    final params are those of its group trained alone (merge=False), up to float rounding (XLA's
    kernels depend on the lane count: about 1e-7 in the curves, 1.5e-6 in the weights with the tests'
    XLA optimisation level 0, conftest; long runs drift apart). A wrong branch would differ by 1e-3 or more."""
    cfg = compare.preset("fig3", "tiny", lep_h=(), ppo=False, gaussian=(0.2,), ou=(0.3,))
    assert compare.families(cfg, cfg.groups(), merge=True) == [("ddpg_gaussian", "ddpg_ou")]
    assert compare.families(cfg, cfg.groups()) == [("ddpg_gaussian",), ("ddpg_ou",)]
    merged, alone = tmp_path / "merged", tmp_path / "alone"
    assert compare.run(cfg, merged, verbose=False, merge=True)["finished"]
    assert compare.run(cfg, alone, verbose=False)["finished"]
    ga, gb = compare.load_groups(merged), compare.load_groups(alone)
    assert sorted(ga) == sorted(gb) == ["ddpg_gaussian", "ddpg_ou"]
    assert str(ga["ddpg_ou"]["program"]) == "ddpg_gaussian+ddpg_ou" and str(gb["ddpg_ou"]["program"]) == "ddpg_ou"
    for g in ga:
        np.testing.assert_allclose(ga[g]["curve"], gb[g]["curve"], rtol=1e-5, atol=1e-6)
        for k in ("lane_value", "lane_instance", "lane_seed", "values"):
            np.testing.assert_array_equal(ga[g][k], gb[g][k])
        pa, pb = np.load(merged / "groups" / f"{g}_params.npz"), np.load(alone / "groups" / f"{g}_params.npz")
        assert pa.files == pb.files
        for k in pa.files:
            if pa[k].dtype.kind in "fc":
                np.testing.assert_allclose(pa[k], pb[k], rtol=1e-4, atol=1e-5)
            else:  # the tree structure, counts
                np.testing.assert_array_equal(pa[k], pb[k])
    assert not np.array_equal(ga["ddpg_gaussian"]["curve"], ga["ddpg_ou"]["curve"])
    assert json.loads((merged / "config.json").read_text())["programs"] == ["ddpg_gaussian+ddpg_ou"]


def test_lep_groups_in_one_program_equal_each_group_alone(tmp_path):
    """run(merge=True) also trains the DDPG + LEP groups of several h as one switch program (every
    lane carries each LEP, and samples its own group's); each lane matches its group run alone, up to
    float rounding. Both runs share one pipeline directory, so the pipeline is trained once. The LSTM
    steps fuse differently among 2 branches, so rounding grows faster than for the action-noise groups:
    measured 6e-8 at the first evaluation (200 steps), 1e-6 at the second, 3e-5 in the weights. A
    wrong branch, model or observation would differ by orders of magnitude more."""
    cfg = compare.preset("fig3", "tiny", gaussian=(), ou=(), ppo=False, lep_h=(10, 5))
    assert compare.families(cfg, cfg.groups(), merge=True) == [("lep_h10", "lep_h5")]
    pipe, merged, alone = tmp_path / "pipe", tmp_path / "merged", tmp_path / "alone"
    assert compare.run(cfg, merged, verbose=False, merge=True, pipeline_dir=pipe)["finished"]
    assert compare.run(cfg, alone, verbose=False, pipeline_dir=pipe)["finished"]
    ga, gb = compare.load_groups(merged), compare.load_groups(alone)
    assert sorted(ga) == sorted(gb) == ["lep_h10", "lep_h5"]
    assert str(ga["lep_h5"]["program"]) == "lep_h10+lep_h5"
    for g in ga:
        np.testing.assert_allclose(ga[g]["curve"][:, 0], gb[g]["curve"][:, 0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(ga[g]["curve"], gb[g]["curve"], rtol=1e-4, atol=1e-5)
        pa, pb = np.load(merged / "groups" / f"{g}_params.npz"), np.load(alone / "groups" / f"{g}_params.npz")
        for k in pa.files:
            if pa[k].dtype.kind in "fc":
                np.testing.assert_allclose(pa[k], pb[k], rtol=1e-3, atol=3e-4)
    pa, pb = np.load(merged / "groups" / "lep_h10_params.npz"), np.load(merged / "groups" / "lep_h5_params.npz")
    assert any(pa[k].dtype.kind == "f" and not np.array_equal(pa[k], pb[k]) for k in pa.files)  # other LEPs
    meta = json.loads((merged / "config.json").read_text())
    assert meta["programs"] == ["lep_h10+lep_h5"] and meta["leps"]["lep_h5"]["path"].startswith(str(pipe))
    with pytest.raises(ValueError, match="share a program"):
        compare._prepare(cfg, ("lep_h10", "lep_h5"))  # no models
