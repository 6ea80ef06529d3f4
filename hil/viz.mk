# Visualization benchmark: what publishing costs the station's cycle, and a HIL run's speed with run.mcap and a
# live Foxglove client against the same run without (alternated runs).
.PHONY: bench-viz
BENCH_TARGETS += bench-viz
bench-viz: setup firmware
	@$(PY) -m hil.run.bench_viz --seconds 60 --runs 3
