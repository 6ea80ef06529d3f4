# HIL world benchmark: real-time factor of the physics, sensors, radio and safety monitor without firmware.
.PHONY: bench-hil-world
BENCH_TARGETS += bench-hil-world
bench-hil-world: venv
	@$(PY) -m hil.bench_world --seconds 300
