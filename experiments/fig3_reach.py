"""Paper Fig. 3: task 1 (reach): DDPG + LEP1 vs DDPG (Gaussian / OU sigma grid) vs PPO, 6 instances.

The config is ``lepjax.experiments.config("fig3", PRESET)`` (``--print-config`` shows it; presets
``quick`` for this CPU, ``paper`` for a GPU, ``tiny`` for tests); the runner is
``lepjax.experiments.reproduce`` (resumable run directory, see its docstring).

    python experiments/fig3_reach.py --preset quick            # same as: lepjax reproduce fig3 --preset quick
    python experiments/fig3_reach.py --preset paper --print-config
"""
import sys

from lepjax.experiments import script_main

if __name__ == "__main__":
    sys.exit(script_main("fig3"))
