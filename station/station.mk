# Station benchmark: median time of one control cycle for 3 robots (target <= 50 us), and for N = 2, 3, 4, 6, 10, 12.
.PHONY: bench-station
## bench-station: median time of the station's control cycle for 3 robots
bench-station: setup
	@$(PY) -m station.bench_control --json $(BUILD)/bench/station_control.json

BENCH_TARGETS += bench-station
