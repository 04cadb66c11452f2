"""lepjax._config: CPU devices from LEPJAX_HOST_DEVICES (N, or auto: one per core; an XLA_FLAGS count
wins; default DEFAULT_HOST_DEVICES), and only mujoco-mjx's two "Failed to import warp" lines are dropped."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from lepjax import _config

ROOT = Path(__file__).resolve().parents[1]
PROBE = "import lepjax, jax; print(jax.local_device_count(), jax.devices()[0].platform)"


def test_host_device_flag_is_added_once_and_never_over_a_given_count():
    flag = "--xla_force_host_platform_device_count"
    assert _config.xla_flags_with_host_devices("--a=1", 4) == f"--a=1 {flag}=4"
    assert _config.xla_flags_with_host_devices(f"{flag}=2", 4) == f"{flag}=2"
    assert _config.xla_flags_with_host_devices("", 1) == ""
    assert _config.host_device_count({"LEPJAX_HOST_DEVICES": "3"}) == 3
    assert _config.host_device_count({"LEPJAX_HOST_DEVICES": "auto"}) == len(os.sched_getaffinity(0))
    assert _config.host_device_count({}) == int(_config.DEFAULT_HOST_DEVICES)


def test_host_device_count_falls_back_to_one_with_a_one_line_message(capsys):
    assert _config.host_device_count({"LEPJAX_HOST_DEVICES": "zero"}) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "LEPJAX_HOST_DEVICES='zero' is not a positive int or 'auto'" in err


def _probe(**env_over):
    env = {k: v for k, v in os.environ.items() if k != "LEPJAX_HOST_DEVICES"}
    env["XLA_FLAGS"] = re.sub(r"--xla_force_host_platform_device_count=\S+", "", env.get("XLA_FLAGS", ""))
    env.update(env_over, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def test_the_process_gets_the_cpu_devices_asked_for():
    assert _probe() == [_config.DEFAULT_HOST_DEVICES, "cpu"]
    assert _probe(LEPJAX_HOST_DEVICES="auto") == [str(len(os.sched_getaffinity(0))), "cpu"]
    assert _probe(LEPJAX_HOST_DEVICES="3") == ["3", "cpu"]


@pytest.mark.parametrize("line,dropped", [
    ("Failed to import warp: No module named 'warp'", True),
    ("Failed to import mujoco_warp: No module named 'warp'", True),
    ("Failed to import warp: CUDA driver version is insufficient", False),  # a real error still shows
    ("Failed to import mujoco_warp: No module named 'warp.sparse'", False),
])
def test_only_the_absent_warp_lines_are_dropped(line, dropped):
    assert bool(_config.WARP_ABSENT.match(line)) is dropped


def test_importing_mjx_through_lepjax_prints_nothing():
    proc = subprocess.run([sys.executable, "-c", "import lepjax\nfrom mujoco import mjx\nimport lepjax.envs"],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and "Failed to import" not in proc.stderr
