# The HIL's native core: build/hil/libhilnative.so, C99 loaded by the Python HIL with ctypes (hil/native.py).
# It holds the lockstep loop's hot path: the engine that runs whole ticks (sensors, the radio or CAN model, every
# robot's step, the world's physics sub-steps, contacts and safety monitor), the HIL link's MAVLink framing; the
# Python classes keep their interfaces and are the models' references. It links the firmware library
# (build/hil/libcsrobot.so, firmware/ports/lib/lib.mk, found beside it through its run path): the firmware's own
# mav_codec.c frames the HIL link, and cs_lib_robot_step runs robots in-process.
# Same warnings as the firmware; -fPIC for the shared object. Uses FW_* from firmware/firmware.mk.

HIL_NATIVE_SRC    := $(sort $(wildcard hil/native/*.c))
HIL_NATIVE_HDR    := $(sort $(wildcard hil/native/*.h))
HIL_NATIVE_LIB    := $(BUILD)/hil/libhilnative.so
HIL_NATIVE_CFLAGS := $(FW_STD) $(FW_WARN) -O2 -g -fPIC -fvisibility=hidden $(FW_INC) -I$(LIB_PORT) -Ihil/native \
                     -D_POSIX_C_SOURCE=200809L
HIL_NATIVE_LINK   := -L$(BUILD)/hil -lcsrobot -Wl,-rpath,'$$ORIGIN' -lm

$(HIL_NATIVE_LIB): $(HIL_NATIVE_SRC) $(HIL_NATIVE_HDR) $(LIB_PORT_HDR) $(FW_CORE_HDR) $(ROBOT_LIB) | $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FW_CC) $(HIL_NATIVE_CFLAGS) -shared $(HIL_NATIVE_SRC) $(HIL_NATIVE_LINK) -o $@
$(HIL_NATIVE_LIB): $(PROTO_STAMP)

.PHONY: hil-native
## hil-native: build/hil/libhilnative.so, the HIL's native core
hil-native: $(HIL_NATIVE_LIB)
# Everything that runs the HIL needs it: `make firmware` builds what a HIL run starts and loads.
firmware: hil-native
test-py: hil-native
bench-hil-world: hil-native

# The same sources and the firmware library under ASan and UBSan, loaded by the tests of the Python classes that
# drive them (tests/hil/test_lockstep.py, tests/hil/test_world.py) and of the C models and the engine against their
# Python references, with whole runs of library robots (tests/hil/test_native_models.py): the sanitizer runtimes are
# preloaded into Python, which is not instrumented itself (leak checks off: they would report the interpreter's own
# allocations).
HIL_NATIVE_SAN_LIB := $(BUILD)/hil-san/libhilnative.so
HIL_NATIVE_SAN_CFLAGS := $(FW_STD) $(FW_WARN) -O1 -g -fPIC -fvisibility=hidden $(FW_SAN) $(FW_INC) -I$(LIB_PORT) \
                         -Ihil/native -D_POSIX_C_SOURCE=200809L
$(HIL_NATIVE_SAN_LIB): $(HIL_NATIVE_SRC) $(HIL_NATIVE_HDR) $(LIB_PORT_HDR) $(FW_CORE_HDR) $(ROBOT_LIB_SAN) \
    | $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FW_CC) $(HIL_NATIVE_SAN_CFLAGS) -shared $(HIL_NATIVE_SRC) -L$(BUILD)/hil-san -lcsrobot -Wl,-rpath,'$$ORIGIN' \
	  -lm -o $@
$(HIL_NATIVE_SAN_LIB): $(PROTO_STAMP)

.PHONY: test-hil-native-san
## test-hil-native-san: the tests of the HIL native core against its ASan and UBSan build
test-hil-native-san: setup $(HIL_NATIVE_SAN_LIB) $(PROTO_PY_STAMP)
	@mkdir -p $(RESULTS)
	@LD_PRELOAD="$$($(FW_CC) -print-file-name=libasan.so):$$($(FW_CC) -print-file-name=libubsan.so)" \
	  ASAN_OPTIONS=detect_leaks=0 UBSAN_OPTIONS=halt_on_error=1 CLUSTERSPACE_HIL_NATIVE=$(HIL_NATIVE_SAN_LIB) \
	  $(PY) -m pytest -q -p no:cacheprovider --junitxml=$(RESULTS)/pytest-hil-native-san.xml \
	  tests/hil/test_lockstep.py tests/hil/test_world.py tests/hil/test_native_models.py
TEST_C_TARGETS += test-hil-native-san
