# Firmware host build and host unit tests (Unity, under ASan and UBSan).
# Core modules: firmware/core/*.c (portable C99, no hardware). Tests: firmware/tests/test_*.c, one binary each.

FW_CC        ?= gcc
FW_WARN      := -Wall -Wextra -Werror -pedantic -Wshadow -Wdouble-promotion -Wconversion -Wno-sign-conversion
FW_STD       ?= -std=c99
FW_INC       := -Ifirmware/core -Ifirmware/hal -I$(BUILD)/generated/c
FW_SAN       := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
FW_HOST_CFLAGS := $(FW_STD) $(FW_WARN) -O1 -g $(FW_SAN) $(FW_INC) -D_POSIX_C_SOURCE=200809L
UNITY_CFLAGS := -std=c99 -O1 -g $(FW_SAN) -I$(UNITY_DIR)/src -DUNITY_INCLUDE_DOUBLE -DUNITY_SUPPORT_64

FW_CORE_SRC  := $(sort $(wildcard firmware/core/*.c))
FW_CORE_HDR  := $(sort $(wildcard firmware/core/*.h firmware/hal/*.h))
FW_TEST_SRC  := $(sort $(wildcard firmware/tests/test_*.c))
FW_TEST_BINS := $(patsubst firmware/tests/%.c,$(BUILD)/host/tests/%,$(FW_TEST_SRC))
FW_HOST_OBJ  := $(patsubst firmware/core/%.c,$(BUILD)/host/obj/%.o,$(FW_CORE_SRC))
# Generated headers (protocol.mk sets FW_GENERATED to its stamp) must exist before any core file compiles.
FW_GENERATED ?=

$(BUILD)/host/obj/%.o: firmware/core/%.c $(FW_CORE_HDR) | $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FW_CC) $(FW_HOST_CFLAGS) -c $< -o $@

$(BUILD)/host/obj/unity.o: $(UNITY_SRC)
	@mkdir -p $(@D)
	$(FW_CC) $(UNITY_CFLAGS) -c $< -o $@

$(BUILD)/host/tests/%: firmware/tests/%.c $(FW_HOST_OBJ) $(BUILD)/host/obj/unity.o $(FW_CORE_HDR) $(wildcard firmware/tests/*.h)
	@mkdir -p $(@D)
	$(FW_CC) $(FW_HOST_CFLAGS) -I$(UNITY_DIR)/src -DUNITY_INCLUDE_DOUBLE -Ifirmware/tests $< \
	  $(FW_HOST_OBJ) $(BUILD)/host/obj/unity.o -lm -o $@

.PHONY: firmware-tests test-fw-host cppcheck
## firmware-tests: build the host Unity test binaries (ASan and UBSan)
firmware-tests: $(FW_TEST_BINS)

## test-fw-host: run the Unity tests on the host under ASan and UBSan
test-fw-host: setup $(FW_TEST_BINS)
	@$(PY) tests/run_unity.py --label host $(FW_TEST_BINS)

## cppcheck: static analysis of the firmware, its ports and the HIL native core
cppcheck: apt | $(FW_GENERATED)
	@cppcheck --quiet --error-exitcode=1 --std=c99 --enable=warning,portability,performance \
	  --inline-suppr --suppress=missingIncludeSystem --suppress=toomanyconfigs $(FW_INC) -Ihil/native firmware/core firmware/ports hil/native \
	  && echo "cppcheck: clean"

TEST_C_TARGETS += test-fw-host cppcheck

# Cheap matrix entries over every core source, warnings as errors: gcc -std=c11, clang -std=c99, and
# arm-none-eabi-gcc for the Cortex-M4F, where any double-precision helper (__aeabi_d*) or double libm call
# (sin, cos, atan2, sqrt... instead of sinf...) left in the objects fails the check.
FW_MATRIX_DIR := $(BUILD)/matrix
FW_ARM_MATRIX_FLAGS := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os -ffunction-sections
FW_DOUBLE_SYMS := '^__aeabi_(d[a-z0-9]*|[a-z0-9]*2d)$$|^(sin|cos|tan|atan2|atan|sqrt|fabs|floor|ceil|fmod|exp|log|pow)$$'
.PHONY: fw-std-matrix
## fw-std-matrix: build the core with gcc -std=c11, clang -std=c99 and arm-none-eabi-gcc (single precision only)
fw-std-matrix: apt | $(FW_GENERATED)
	@mkdir -p $(FW_MATRIX_DIR)
	@set -e; for src in $(FW_CORE_SRC); do \
	  name=$$(basename $$src .c); \
	  gcc -std=c11 $(FW_WARN) -O2 $(FW_INC) -c $$src -o $(FW_MATRIX_DIR)/$$name.c11.o; \
	  clang -std=c99 $(FW_WARN) -O2 $(FW_INC) -c $$src -o $(FW_MATRIX_DIR)/$$name.clang.o; \
	  arm-none-eabi-gcc -std=c99 $(FW_WARN) $(FW_ARM_MATRIX_FLAGS) $(FW_INC) -c $$src -o $(FW_MATRIX_DIR)/$$name.arm.o; \
	  bad=$$(arm-none-eabi-nm -u $(FW_MATRIX_DIR)/$$name.arm.o | awk '{print $$2}' | grep -E $(FW_DOUBLE_SYMS) || true); \
	  if [ -n "$$bad" ]; then echo "fw-std-matrix: $$src uses double precision: $$bad" >&2; exit 1; fi; \
	done; \
	echo "fw-std-matrix: core builds with gcc -std=c11, clang -std=c99 and arm-none-eabi-gcc (single precision only)"

TEST_C_TARGETS += fw-std-matrix
