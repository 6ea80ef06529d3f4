# Speed against Robotarium's simulator on the same job, alternated in one run (make bench-compare). Robotarium and
# what it needs go into their own venv (requirements-compare.txt), never into .venv.
COMPARE_VENV := $(BUILD)/compare-venv
COMPARE_STAMP := $(COMPARE_VENV)/.stamp
$(COMPARE_STAMP): requirements-compare.txt
	@$(PYTHON) -m venv $(COMPARE_VENV)
	@$(COMPARE_VENV)/bin/python -m pip install -q --disable-pip-version-check -r requirements-compare.txt
	@touch $@

.PHONY: bench-compare
BENCH_TARGETS += bench-compare
## bench-compare: fig6_escort with the firmware library against Robotarium's simulator, alternated, as ratios
bench-compare: setup firmware $(COMPARE_STAMP)
	@$(PY) -m hil.compare.bench --python $(COMPARE_VENV)/bin/python --rounds 3
