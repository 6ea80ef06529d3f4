# The firmware as a library: build/hil/libcsrobot.so, the core (firmware/core) and the in-memory port
# (firmware/ports/lib), which the HIL's native core steps in-process (`--firmware lib`) and links against (its
# MAVLink framing is this library's mav_codec.c). build/hil-san/libcsrobot.so: the same under ASan and UBSan, for the
# native core's sanitizer build. Uses FW_* from firmware/firmware.mk.

LIB_PORT      := firmware/ports/lib
LIB_PORT_SRC  := $(LIB_PORT)/robot_lib.c
LIB_PORT_HDR  := $(LIB_PORT)/robot_lib.h
ROBOT_LIB     := $(BUILD)/hil/libcsrobot.so
ROBOT_LIB_SAN := $(BUILD)/hil-san/libcsrobot.so
ROBOT_LIB_CFLAGS     := $(FW_STD) $(FW_WARN) -O2 -g -fPIC $(FW_INC) -I$(LIB_PORT)
ROBOT_LIB_SAN_CFLAGS := $(FW_STD) $(FW_WARN) -O1 -g -fPIC $(FW_SAN) $(FW_INC) -I$(LIB_PORT)

$(ROBOT_LIB): $(FW_CORE_SRC) $(FW_CORE_HDR) $(LIB_PORT_SRC) $(LIB_PORT_HDR) | $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FW_CC) $(ROBOT_LIB_CFLAGS) -shared $(FW_CORE_SRC) $(LIB_PORT_SRC) -lm -o $@
$(ROBOT_LIB_SAN): $(FW_CORE_SRC) $(FW_CORE_HDR) $(LIB_PORT_SRC) $(LIB_PORT_HDR) | $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FW_CC) $(ROBOT_LIB_SAN_CFLAGS) -shared $(FW_CORE_SRC) $(LIB_PORT_SRC) -lm -o $@
$(ROBOT_LIB) $(ROBOT_LIB_SAN): $(PROTO_STAMP)

.PHONY: firmware-lib
## firmware-lib: build/hil/libcsrobot.so, the firmware core and its in-memory port as a shared library
firmware-lib: $(ROBOT_LIB)
firmware: firmware-lib

# The port's Unity tests, beside it, on the host under ASan and UBSan (the library is a host build only).
LIB_PORT_TEST := $(BUILD)/host/tests-lib/test_robot_lib
$(LIB_PORT_TEST): $(LIB_PORT)/test_robot_lib.c $(LIB_PORT_SRC) $(LIB_PORT_HDR) $(FW_HOST_OBJ) $(BUILD)/host/obj/unity.o \
    $(FW_CORE_HDR) firmware/tests/test_link_support.h
	@mkdir -p $(@D)
	$(FW_CC) $(FW_HOST_CFLAGS) -I$(LIB_PORT) -Ifirmware/tests -I$(UNITY_DIR)/src -DUNITY_INCLUDE_DOUBLE $(LIB_PORT)/test_robot_lib.c \
	  $(LIB_PORT_SRC) $(FW_HOST_OBJ) $(BUILD)/host/obj/unity.o -lm -o $@
# test-fw-host's recipe runs $(FW_TEST_BINS) (expanded when it runs).
FW_TEST_BINS += $(LIB_PORT_TEST)
test-fw-host firmware-tests: $(LIB_PORT_TEST)
