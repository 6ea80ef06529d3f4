# Fuzzing: libFuzzer harnesses (Debian's clang, -fsanitize=fuzzer,address,undefined) for the firmware's radio bytes,
# CAN FD frames and (when firmware/core/link.c exists) the full dispatch to the robot.
#   make fuzz [FUZZ_SECONDS=N]   each harness for N seconds (default 60): executions and findings per harness
#   make test                    each harness briefly (FUZZ_SMOKE_SECONDS) through test-fuzz-smoke, plus the
#                                regression inputs of protocol/vectors/regressions/<harness>/
# Seeds and the dictionary are built from protocol/vectors/*.json into build/fuzz/seeds/; the working corpora
# (build/fuzz/corpus/) persist between runs; crash inputs land in build/fuzz/findings/<harness>/.
# Included after protocol.mk and firmware.mk (the Makefile includes firmware/fuzz/*.mk last).

FUZZ_CC        := clang
FUZZ_DIR       := $(BUILD)/fuzz
FUZZ_SAN       := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
FUZZ_CFLAGS    := -std=c99 $(FW_WARN) -O1 -g $(FUZZ_SAN) $(FW_INC) -Ifirmware/fuzz -D_POSIX_C_SOURCE=200809L
FUZZ_SECONDS   ?= 60
FUZZ_SMOKE_SECONDS ?= 4
FUZZ_REGRESSIONS := protocol/vectors/regressions

# The dispatch harness needs the link module (firmware/core/link.h); without it only radio and CAN are built.
FUZZ_SRC       := $(filter-out $(if $(wildcard firmware/core/link.h),,firmware/fuzz/fuzz_dispatch.c), \
                    $(sort $(wildcard firmware/fuzz/fuzz_*.c)))
FUZZ_BINS      := $(patsubst firmware/fuzz/%.c,$(FUZZ_DIR)/bin/%,$(FUZZ_SRC))
FUZZ_CORE_OBJ  := $(patsubst firmware/core/%.c,$(FUZZ_DIR)/obj/%.o,$(FW_CORE_SRC))
FUZZ_SEEDS_STAMP := $(FUZZ_DIR)/seeds/.stamp

$(FUZZ_DIR)/obj/%.o: firmware/core/%.c $(FW_CORE_HDR) $(FW_GENERATED) | apt
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer-no-link -c $< -o $@

$(FUZZ_DIR)/bin/%: firmware/fuzz/%.c firmware/fuzz/fuzz_common.h $(FUZZ_CORE_OBJ) $(FW_CORE_HDR) $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_CFLAGS) -fsanitize=fuzzer $< $(FUZZ_CORE_OBJ) -lm -o $@

$(FUZZ_SEEDS_STAMP): firmware/fuzz/make_corpus.py $(PROTO_VECTORS) | $(VENV)/.stamp
	@$(PY) firmware/fuzz/make_corpus.py --out $(FUZZ_DIR)/seeds $(PROTO_VECTORS)
	@touch $@

FUZZ_RUN = $(PY) firmware/fuzz/run_fuzz.py --seeds $(FUZZ_DIR)/seeds --corpus $(FUZZ_DIR)/corpus \
             --findings $(FUZZ_DIR)/findings --regressions $(FUZZ_REGRESSIONS)

.PHONY: fuzz fuzz-build test-fuzz-smoke
## fuzz-build: the libFuzzer harnesses and their seeds
fuzz-build: $(FUZZ_BINS) $(FUZZ_SEEDS_STAMP)

## fuzz: each libFuzzer harness (radio bytes, CAN frames, dispatch) for FUZZ_SECONDS (default 60)
fuzz: setup fuzz-build
	@$(FUZZ_RUN) --seconds $(FUZZ_SECONDS) $(FUZZ_BINS)

## test-fuzz-smoke: each harness briefly, plus the regression inputs (part of make test)
test-fuzz-smoke: setup fuzz-build
	@$(FUZZ_RUN) --seconds $(FUZZ_SMOKE_SECONDS) --results $(RESULTS) $(FUZZ_BINS)

TEST_C_TARGETS += test-fuzz-smoke
