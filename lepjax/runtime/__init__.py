"""Runtime layer: programs, compile cache and precompile, lanes, run records, progress."""
