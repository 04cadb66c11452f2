"""Paper Fig. 7: task 4 pooled over every parametrization tried (fig6's runs, same directory).

The config is ``lepjax.experiments.config("fig7", PRESET)`` (``--print-config`` shows it; presets
``quick`` for this CPU, ``paper`` for a GPU, ``tiny`` for tests); the runner is
``lepjax.experiments.reproduce`` (resumable run directory, see its docstring).

    python experiments/fig7_robustness.py --preset quick            # same as: lepjax reproduce fig7 --preset quick
    python experiments/fig7_robustness.py --preset paper --print-config
"""
import sys

from lepjax.experiments import script_main

if __name__ == "__main__":
    sys.exit(script_main("fig7"))
