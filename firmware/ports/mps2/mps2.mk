# Cortex-M4 port for QEMU's mps2-an386: the Unity tests on the emulated core, the robot image, sizes, cycle bench.
# Uses FW_WARN, FW_STD, FW_INC, FW_CORE_SRC, FW_CORE_HDR, FW_TEST_SRC and FW_GENERATED from firmware/firmware.mk.

ARM_CC       := arm-none-eabi-gcc
ARM_SIZE     := arm-none-eabi-size
ARM_PORT     := firmware/ports/mps2
ARM_BUILD    := $(BUILD)/arm
ARM_ARCH     := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
ARM_CFLAGS   := $(FW_STD) $(FW_WARN) -Os -g $(ARM_ARCH) -ffunction-sections -fdata-sections -fno-common \
                $(FW_INC) -I$(ARM_PORT)
ARM_LDFLAGS  := $(ARM_ARCH) --specs=nano.specs -nostartfiles -T$(ARM_PORT)/mps2.ld -Wl,--gc-sections \
                -Wl,--no-warn-rwx-segments
ARM_LIBS     := -lm
ARM_UNITY_CFLAGS := -std=c99 -Os -g $(ARM_ARCH) -ffunction-sections -fdata-sections \
                -DUNITY_INCLUDE_CONFIG_H -I$(ARM_PORT) -I$(UNITY_DIR)/src
# The robot's flash and RAM budget (the linker script enforces it too).
ARM_FLASH_BUDGET := 65536
ARM_RAM_BUDGET   := 16384

# The port without main: startup, semihosting, UARTs, SysTick, board HAL.
ARM_PORT_SRC := $(ARM_PORT)/startup.c $(ARM_PORT)/semihost.c $(ARM_PORT)/systick.c $(ARM_PORT)/uart.c \
                $(ARM_PORT)/board.c
ARM_PORT_HDR := $(wildcard $(ARM_PORT)/*.h) $(ARM_PORT)/mps2.ld
ARM_PORT_OBJ := $(patsubst $(ARM_PORT)/%.c,$(ARM_BUILD)/obj/port/%.o,$(ARM_PORT_SRC))
ARM_CORE_OBJ := $(patsubst firmware/core/%.c,$(ARM_BUILD)/obj/core/%.o,$(FW_CORE_SRC))
ARM_TEST_ELFS := $(patsubst firmware/tests/%.c,$(ARM_BUILD)/tests/%.elf,$(FW_TEST_SRC))
ARM_ROBOT_ELF := $(ARM_BUILD)/robot.elf
ARM_BENCH_ELF := $(ARM_BUILD)/bench_cycles.elf
ARM_PROBE_ELF := $(ARM_BUILD)/probe.elf
ARM_SELFTEST_ELF := $(ARM_BUILD)/uart_selftest.elf

# QEMU: deterministic guest time, semihosting for output and exit status, no serial ports, no monitor.
QEMU_ARM      := qemu-system-arm -M mps2-an386 -nographic -monitor none \
                 -semihosting-config enable=on,target=native -icount shift=0,align=off,sleep=off
QEMU_TIMEOUT_S ?= 60

$(ARM_BUILD)/obj/port/%.o: $(ARM_PORT)/%.c $(ARM_PORT_HDR) $(FW_CORE_HDR) | apt $(FW_GENERATED)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(ARM_EXTRA_CFLAGS) -c $< -o $@

# The probe runs one Unity test of its own (a failing one: the exit status must say so).
$(ARM_BUILD)/obj/port/probe_main.o: ARM_EXTRA_CFLAGS := -DUNITY_INCLUDE_CONFIG_H -I$(UNITY_DIR)/src
$(ARM_BUILD)/obj/port/probe_main.o: | $(UNITY_SRC)

$(ARM_BUILD)/obj/core/%.o: firmware/core/%.c $(FW_CORE_HDR) | apt $(FW_GENERATED)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(ARM_BUILD)/obj/unity.o: $(UNITY_SRC) $(ARM_PORT)/unity_config.h $(ARM_PORT)/semihost.h | apt
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_UNITY_CFLAGS) -c $< -o $@

$(ARM_BUILD)/obj/tests/%.o: firmware/tests/%.c $(FW_CORE_HDR) $(ARM_PORT)/unity_config.h \
    $(wildcard firmware/tests/*.h) | apt $(UNITY_SRC) $(FW_GENERATED)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) -DUNITY_INCLUDE_CONFIG_H -I$(UNITY_DIR)/src -Ifirmware/tests -c $< -o $@

$(ARM_BUILD)/tests/%.elf: $(ARM_BUILD)/obj/tests/%.o $(ARM_CORE_OBJ) $(ARM_PORT_OBJ) $(ARM_BUILD)/obj/unity.o
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) $^ $(ARM_LIBS) -o $@

$(ARM_ROBOT_ELF): $(ARM_BUILD)/obj/port/main.o $(ARM_CORE_OBJ) $(ARM_PORT_OBJ)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) $^ $(ARM_LIBS) -o $@

$(ARM_SELFTEST_ELF): $(ARM_BUILD)/obj/port/uart_selftest_main.o $(ARM_CORE_OBJ) $(ARM_PORT_OBJ)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) $^ $(ARM_LIBS) -o $@

# The bench measures the robot's control tick as soon as the robot application is there.
ifneq ($(wildcard firmware/core/robot.h),)
$(ARM_BUILD)/obj/port/bench_main.o: ARM_EXTRA_CFLAGS := -DMPS2_BENCH_ROBOT_TICK=1
endif

$(ARM_BENCH_ELF): $(ARM_BUILD)/obj/port/bench_main.o $(ARM_CORE_OBJ) $(ARM_PORT_OBJ)
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) $^ $(ARM_LIBS) -o $@

$(ARM_PROBE_ELF): $(ARM_BUILD)/obj/port/probe_main.o $(ARM_CORE_OBJ) $(ARM_PORT_OBJ) $(ARM_BUILD)/obj/unity.o
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_LDFLAGS) -Wl,-Map=$(@:.elf=.map) $^ $(ARM_LIBS) -o $@

.PHONY: firmware-arm firmware-arm-tests firmware-arm-images test-fw-qemu size bench-fw-cycles
## firmware-arm: build/arm/robot.elf, the robot image for qemu-system-arm -M mps2-an386
firmware-arm: $(ARM_ROBOT_ELF)
## firmware-arm-tests: the Unity tests as Cortex-M4 images
firmware-arm-tests: $(ARM_TEST_ELFS)
# Everything tests/firmware/test_qemu_*.py runs (pytest builds nothing itself).
## firmware-arm-images: every image the QEMU tests run (robot, probe, cycle bench, UART self-test)
firmware-arm-images: $(ARM_ROBOT_ELF) $(ARM_PROBE_ELF) $(ARM_BENCH_ELF) $(ARM_SELFTEST_ELF)

## test-fw-qemu: run the Unity tests on the emulated Cortex-M4 (exit status through semihosting)
test-fw-qemu: setup $(ARM_TEST_ELFS)
	@$(PY) tests/run_unity.py --label qemu --timeout $(QEMU_TIMEOUT_S) \
	  --runner '$(QEMU_ARM) -serial null -kernel {}' $(ARM_TEST_ELFS)

## size: flash and RAM of every image against the 64 KiB / 16 KiB budget
# text = code + constants (+ .data's flash copy is in data), data = initialised RAM, bss = zeroed RAM incl. stack.
size: $(ARM_ROBOT_ELF) $(ARM_BENCH_ELF) $(ARM_PROBE_ELF) $(ARM_SELFTEST_ELF) $(ARM_TEST_ELFS)
	@$(ARM_SIZE) $^
	@$(ARM_SIZE) $^ | awk -v flash=$(ARM_FLASH_BUDGET) -v ram=$(ARM_RAM_BUDGET) 'NR > 1 { \
	    f = $$1 + $$2; r = $$2 + $$3; bad = bad || f > flash || r > ram; \
	    printf "%-40s flash %6d of %d (%3d%%)  RAM %6d of %d (%3d%%, stack included)\n", \
	      $$6, f, flash, 100 * f / flash, r, ram, 100 * r / ram } END { exit bad }'

## bench-fw-cycles: cycles of one firmware tick on the Cortex-M4 (QEMU -icount)
bench-fw-cycles: $(ARM_BENCH_ELF)
	@timeout --kill-after=5 $(QEMU_TIMEOUT_S) $(QEMU_ARM) -serial null -kernel $(ARM_BENCH_ELF)

TEST_C_TARGETS += test-fw-qemu
BENCH_TARGETS += bench-fw-cycles
