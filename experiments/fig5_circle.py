"""Paper Fig. 5: task 3 (circle in free space) with LEP1 vs DDPG vs PPO, 18 instances.

The config is ``lepjax.experiments.config("fig5", PRESET)`` (``--print-config`` shows it; presets
``quick`` for this CPU, ``paper`` for a GPU, ``tiny`` for tests); the runner is
``lepjax.experiments.reproduce`` (resumable run directory, see its docstring).

    python experiments/fig5_circle.py --preset quick            # same as: lepjax reproduce fig5 --preset quick
    python experiments/fig5_circle.py --preset paper --print-config
"""
import sys

from lepjax.experiments import script_main

if __name__ == "__main__":
    sys.exit(script_main("fig5"))
