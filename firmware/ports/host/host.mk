# Host port: build/host/robot (one robot's firmware as a host process, -O2) and build/host/robot-san (the same under
# ASan and UBSan, which tests/firmware/test_robot_binary.py runs). Uses FW_* from firmware/firmware.mk.

HOST_PORT      := firmware/ports/host
HOST_PORT_SRC  := $(HOST_PORT)/main.c $(HOST_PORT)/host_io.c
HOST_PORT_HDR  := $(wildcard $(HOST_PORT)/*.h)
HOST_OS_DEFS   := -D_XOPEN_SOURCE=700 -D_DEFAULT_SOURCE
HOST_REL_CFLAGS := $(FW_STD) $(FW_WARN) -O2 -g $(FW_INC) -I$(HOST_PORT) $(HOST_OS_DEFS)
HOST_SAN_CFLAGS := $(FW_STD) $(FW_WARN) -O1 -g $(FW_SAN) $(FW_INC) -I$(HOST_PORT) $(HOST_OS_DEFS)
HOST_ROBOT     := $(BUILD)/host/robot
HOST_ROBOT_SAN := $(BUILD)/host/robot-san
HOST_REL_CORE_OBJ := $(patsubst firmware/core/%.c,$(BUILD)/host/obj-rel/%.o,$(FW_CORE_SRC))

$(BUILD)/host/obj-rel/%.o: firmware/core/%.c $(FW_CORE_HDR) | $(FW_GENERATED)
	@mkdir -p $(@D)
	$(FW_CC) $(HOST_REL_CFLAGS) -c $< -o $@
$(HOST_REL_CORE_OBJ): $(PROTO_STAMP)

$(HOST_ROBOT): $(HOST_PORT_SRC) $(HOST_PORT_HDR) $(HOST_REL_CORE_OBJ) $(FW_CORE_HDR)
	@mkdir -p $(@D)
	$(FW_CC) $(HOST_REL_CFLAGS) $(HOST_PORT_SRC) $(HOST_REL_CORE_OBJ) -lm -o $@

$(HOST_ROBOT_SAN): $(HOST_PORT_SRC) $(HOST_PORT_HDR) $(FW_HOST_OBJ) $(FW_CORE_HDR)
	@mkdir -p $(@D)
	$(FW_CC) $(HOST_SAN_CFLAGS) $(HOST_PORT_SRC) $(FW_HOST_OBJ) -lm -o $@

.PHONY: firmware firmware-host-images
## firmware: build/host/robot, its ASan build robot-san, the HIL native core and the generated dialect
firmware: $(HOST_ROBOT) $(HOST_ROBOT_SAN)
## firmware-host-images: the same as firmware (what the tests of the host binaries need)
firmware-host-images: firmware
test-py: firmware
