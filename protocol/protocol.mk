# Protocol: the clusterspace MAVLink 2 dialect, generated at build time by the pinned pymavlink's mavgen.
#   build/generated/c/          C headers (mavgen --lang=C --wire-protocol=2.0), included only through firmware/core/cs_mavlink.h
#   build/generated/python/     clusterspace.py: station.link.dialect loads it in-process (nothing else is needed for
#                               the station, the HIL and mavutil.mavlink_connection(url, dialect="clusterspace")); for
#                               other processes of the .venv (mavlogdump.py --dialect clusterspace) it is also copied
#                               into the .venv's pymavlink/dialects/v20 and v10 (python -m station.link.dialect install)
#   build/generated/c/cs_vectors.h   the shared test vectors of protocol/vectors/ as C data (no file I/O in tests)
#   build/generated/c/cs_constants.h the shared facts of protocol/constants.toml and the XML's CS_* enums as C macros
#                               (protocol/tools/gen_constants.py; the station and the HIL read the same two files)
# Generation reruns only when the XML, constants.toml (or this file) changes. Nothing generated is committed.

PROTO_XML       := protocol/clusterspace.xml
PROTO_CONSTANTS := protocol/constants.toml
PROTO_CONST_H   := $(BUILD)/generated/c/cs_constants.h
PROTO_GEN       := $(BUILD)/generated
PROTO_STAMP     := $(STAMPS)/mavgen
PROTO_PY_STAMP  := $(STAMPS)/mavgen-dialect-link
PROTO_VECTORS   := $(sort $(wildcard protocol/vectors/*.json))
PROTO_VEC_H     := $(PROTO_GEN)/c/cs_vectors.h
# Ask the installed pymavlink where it lives (python version independent).
PROTO_PYMAVLINK  = $$($(PY) -c 'import os, pymavlink; print(os.path.dirname(pymavlink.__file__))')

$(PROTO_STAMP): $(PROTO_XML) $(PROTO_CONSTANTS) protocol/tools/gen_constants.py station/constants.py protocol/protocol.mk \
    | $(VENV)/.stamp
	@echo "mavgen: generating the clusterspace dialect (C and Python) into $(PROTO_GEN)"
	@rm -rf $(PROTO_GEN)/xml $(PROTO_GEN)/c $(PROTO_GEN)/python && mkdir -p $(PROTO_GEN)/xml $(PROTO_GEN)/python $(STAMPS)
	@pm=$(PROTO_PYMAVLINK); cp $(PROTO_XML) $$pm/dialects/v20/common.xml $$pm/dialects/v20/standard.xml \
	  $$pm/dialects/v20/minimal.xml $(PROTO_GEN)/xml/
	@$(PY) -m pymavlink.tools.mavgen --lang=C --wire-protocol=2.0 --strict-units \
	  -o $(PROTO_GEN)/c $(PROTO_GEN)/xml/clusterspace.xml >$(PROTO_GEN)/mavgen-c.log 2>&1 \
	  || { cat $(PROTO_GEN)/mavgen-c.log; exit 1; }
	@$(PY) -m pymavlink.tools.mavgen --lang=Python3 --wire-protocol=2.0 --strict-units \
	  -o $(PROTO_GEN)/python/clusterspace.py $(PROTO_GEN)/xml/clusterspace.xml >$(PROTO_GEN)/mavgen-py.log 2>&1 \
	  || { cat $(PROTO_GEN)/mavgen-py.log; exit 1; }
	@$(PY) protocol/tools/gen_constants.py --out $(PROTO_CONST_H)
	@touch $@

# The .venv may be recreated without the XML changing: copy again then, without regenerating.
$(PROTO_PY_STAMP): $(PROTO_STAMP) $(VENV)/.stamp station/link/dialect.py
	@$(PY) -m station.link.dialect install >/dev/null
	@touch $@

$(PROTO_VEC_H): protocol/tools/vectors_to_c.py $(PROTO_VECTORS) $(PROTO_STAMP)
	@$(PY) protocol/tools/vectors_to_c.py --out $@ $(PROTO_VECTORS)

.PHONY: protocol-generate protocol-vectors
## protocol-generate: mavgen C and Python of the dialect, cs_constants.h and the test vectors as C, into build/generated
protocol-generate: $(PROTO_PY_STAMP) $(PROTO_VEC_H)

# Regenerate protocol/vectors/*.json (commit the result after review).
## protocol-vectors: regenerate protocol/vectors/*.json with pymavlink (review, then commit them)
protocol-vectors: $(PROTO_PY_STAMP)
	@$(PY) protocol/tools/make_vectors.py --out protocol/vectors

# The Makefile includes this file first, so FW_GENERATED is set before firmware.mk's rules name it as an order-only
# prerequisite; the normal prerequisites below also make a changed XML rebuild the objects that include it.
FW_GENERATED := $(PROTO_STAMP) $(PROTO_VEC_H)
$(patsubst firmware/core/%.c,$(BUILD)/host/obj/%.o,$(wildcard firmware/core/*.c)): $(PROTO_STAMP)
$(BUILD)/host/tests/test_vectors $(BUILD)/host/tests/test_mav_codec $(BUILD)/host/tests/test_canfd_stream: $(PROTO_VEC_H)
test-py: $(PROTO_PY_STAMP)
# Everything that runs the station or the HIL imports the generated dialect.
demo bench-hil-rtf bench-hil-world bench-station: $(PROTO_PY_STAMP)
