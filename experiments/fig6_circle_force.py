"""Paper Fig. 6: task 4 (circle on the table with force) with LEP2, 50 instances, + final-return distributions.

The config is ``lepjax.experiments.config("fig6", PRESET)`` (``--print-config`` shows it; presets
``quick`` for this CPU, ``paper`` for a GPU, ``tiny`` for tests); the runner is
``lepjax.experiments.reproduce`` (resumable run directory, see its docstring).

    python experiments/fig6_circle_force.py --preset quick            # same as: lepjax reproduce fig6 --preset quick
    python experiments/fig6_circle_force.py --preset paper --print-config
"""
import sys

from lepjax.experiments import script_main

if __name__ == "__main__":
    sys.exit(script_main("fig6"))
