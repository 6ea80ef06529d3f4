# Visualization benchmark: a HIL run's speed with run.mcap against the same run without (ABBA), and what publishing
# costs python -m station's cycle on the wall clock (its CPU per cycle, every thread, against hil serve).
.PHONY: bench-viz
BENCH_TARGETS += bench-viz
## bench-viz: what the visualization costs: hil run with and without run.mcap, python -m station with its options
bench-viz: setup firmware
	@$(PY) -m hil.run.bench_viz --seconds 300 --runs 10
