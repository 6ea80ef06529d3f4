"""Monte Carlo sweeps: many lockstep runs of one scenario over a grid and random ranges of its fields, on local
worker processes or a Ray cluster, with statistics and plots (``python -m hil sweep``).

- spec: sweep files (``load_sweep``, ``Sweep``, ``SweepError``), dotted paths into the scenario, the trials' seeds
- trial: one trial in its own directories (``run_trial``), the same function locally and on Ray
- executors: the local pool (local, worker) and Ray (ray_backend), chosen by name (``executor``)
- results: results.jsonl (what a rerun resumes from) and trials.csv
- summary, plots: summary.json, summary.md and the pictures; the statistics are hil.report.stats
- cli: the ``sweep`` command; bench: trials per hour (``make bench``)
"""
