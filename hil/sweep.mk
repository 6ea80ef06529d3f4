# Monte Carlo sweeps (hil/sweep): their throughput benchmark and the example sweeps the README shows.
# The firmware mode the benchmark uses: the fastest there is (the firmware library in-process; python -m hil run
# --firmware).
SWEEP_BENCH_FIRMWARE ?= lib
SWEEP_EXAMPLES := uwb_noise radio_loss

.PHONY: bench-sweep sweep-examples
BENCH_TARGETS += bench-sweep
## bench-sweep: sweep throughput: trials per hour of 60 s fig6_escort trials on one local worker per core
bench-sweep: setup firmware
	@$(PY) -m hil.sweep.bench --firmware $(SWEEP_BENCH_FIRMWARE) --duration 60 --trials 12

## sweep-examples: run the README's example sweeps (hil/sweeps/*.toml) into out/sweeps/ (about 12 minutes each)
sweep-examples: setup firmware
	@for s in $(SWEEP_EXAMPLES); do $(PY) -m hil sweep hil/sweeps/$$s.toml --out out/sweeps/$$s || exit 1; done
