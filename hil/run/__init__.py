"""Running a scenario: scenario files (scenario), firmware processes (firmware), the lockstep run (sim), the real-time
run for a separate station (serve), the command line (cli) and the benchmarks (bench, bench_world)."""
