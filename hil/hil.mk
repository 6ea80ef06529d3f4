# HIL world benchmark: real-time factor of the physics, sensors, radio and safety monitor without firmware.
.PHONY: bench-hil-world
BENCH_TARGETS += bench-hil-world
## bench-hil-world: real-time factor of the HIL world, sensors, radio and monitor without firmware
bench-hil-world: venv
	@$(PY) -m hil.run.bench_world --seconds 300

# The main job: the paper's escorting mission (Fig. 6) in lockstep HIL with the host firmware.
DEMO_OUT := out/demo
## demo: set up, then fly the paper's escorting mission (Fig. 6) in the HIL: out/demo/report.json, trajectory.png
demo: setup firmware
	@$(PY) -m hil run hil/scenarios/fig6_escort.toml --out $(DEMO_OUT)

# Real-time factor of fig6_escort (3 robots) and escort_10 (10 robots), 300 s each, the firmware library in-process
# and the host binaries as processes side by side (three alternated rounds, the medians and their ratio); QEMU over
# 20 s (its rate is steady; a 300 s QEMU run takes several minutes on 2 cores).
.PHONY: bench-hil-rtf
BENCH_TARGETS += bench-hil-rtf
## bench-hil-rtf: real-time factors of fig6_escort and escort_10, lib vs host firmware (300 s), and QEMU (20 s)
bench-hil-rtf: setup firmware firmware-arm
	@$(PY) -m hil.run.bench --firmware lib,host --rounds 3 --seconds 300 --scenario fig6_escort,escort_10
	@$(PY) -m hil.run.bench --firmware qemu --seconds 20
test-py: firmware-arm

# Speed with N: escorts of 2, 3, 4, 6, 8, 10 and 12 robots with the firmware library and the host binaries (each on
# its scenario's link: the radio at 57600 baud up to 8 robots, 115200 baud for 10, CAN FD for 12), 60 s each; the
# table at the end.
.PHONY: bench-hil-n
BENCH_TARGETS += bench-hil-n
## bench-hil-n: real-time factor and robot-seconds per wall second of escorts of 2 to 12 robots (lib and host)
bench-hil-n: setup firmware
	@$(PY) -m hil.run.bench --firmware lib,host --seconds 60 \
	  --scenario escort_2,fig6_escort,escort_4,escort_6,escort_8_radio,escort_10,escort_12_can
bench-hil-n: $(PROTO_PY_STAMP)

# The README's tables of figures (scenarios, link budget, safety) from the code, on the tests' seeds.
.PHONY: readme-figures
## readme-figures: run the scenarios, faults and attacks on the tests' seeds and rewrite the README's tables
readme-figures: setup firmware protocol-generate
	@$(PY) -m tests.readme_figures
