"""Runtime layer: programs and their compile cache and precompile threads, resumable run records, claims
of shared work, progress. Used by the experiments (units of a campaign, figures, the pipeline) and the
benchmarks; it knows nothing of agents or tasks.

  records   atomic unit directories (written under a temporary name, renamed when complete), JSON / NPZ
            reads that name the file on error, run metadata
  claims    a unit claimed by one worker at a time across processes and hosts, with expiry
  programs  compiled programs cached by key, compiled ahead in background threads
  progress  what is compiling, how many programs are left, elapsed times, training bars
  sharding  lanes split over all visible devices (bitwise the one-device results), memory summaries
"""
