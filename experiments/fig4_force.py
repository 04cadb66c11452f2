"""Paper Fig. 4: task 2 (force on the table) with LEP1 vs DDPG vs PPO, 6 instances.

The config is ``lepjax.experiments.config("fig4", PRESET)`` (``--print-config`` shows it; presets
``quick`` for this CPU, ``paper`` for a GPU, ``tiny`` for tests); the runner is
``lepjax.experiments.reproduce`` (resumable run directory, see its docstring).

    python experiments/fig4_force.py --preset quick            # same as: lepjax reproduce fig4 --preset quick
    python experiments/fig4_force.py --preset paper --print-config
"""
import sys

from lepjax.experiments import script_main

if __name__ == "__main__":
    sys.exit(script_main("fig4"))
