# Station benchmark: median time of one control cycle for 3 robots (target <= 50 us), and for N = 2, 3, 4, 6, 10, 12.
.PHONY: bench-station
## bench-station: median time of the station's control cycle for 3 robots
bench-station: setup
	@$(PY) -m station.bench_control --json $(BUILD)/bench/station_control.json

BENCH_TARGETS += bench-station

# Mutation testing of the station's control core (not part of make test): mutmut, pinned in
# requirements-mutation.txt (installed into .venv on first use), with the settings of pyproject.toml [tool.mutmut].
MUTATION_STAMP := $(VENV)/.stamp-mutation
$(MUTATION_STAMP): requirements-mutation.txt $(VENV)/.stamp
	@$(PY) -m pip install -q --disable-pip-version-check -r requirements-mutation.txt
	@touch $@

.PHONY: mutation
## mutation: mutmut on station/{cluster,control,tracker,fleet,trajectory}.py; prints the score
mutation: setup protocol-generate $(MUTATION_STAMP)
	@$(VENV)/bin/mutmut run --max-children 2 >$(BUILD)/mutation.log 2>&1 || { tail -c 2000 $(BUILD)/mutation.log; exit 1; }
	@$(PY) -m tests.mutation_score
