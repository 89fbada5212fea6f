# firmware/firmware.mk - build and test of the ubot coil-driver firmware.
# Included by the top-level Makefile (paths are relative to the repo root);
# also usable alone: make -f firmware/firmware.mk PY=.venv/bin/python firmware-test
#
# firmware-build  AVR firmware (.elf/.hex) and float reference via CMake + the
#                 AVR toolchain file, host unit tests, libFuzzer target and the
#                 simavr-based emulator, all under build/firmware/
# firmware-test   host unit tests, fuzzer (FW_FUZZ_RUNS inputs), pytest tests/firmware
# firmware-bench  cycle/latency/size table (bench/firmware/run_bench.py)
# firmware-clean  remove build/firmware
#
# Needs (Debian): gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev clang
# libclang-rt-14-dev libgtest-dev cmake make g++.

# When included, do not steal the includer's default goal (restored at the end).
ifneq ($(words $(MAKEFILE_LIST)),1)
FW_SAVED_DEFAULT_GOAL := $(.DEFAULT_GOAL)
endif

PY ?= .venv/bin/python
FW_CMAKE ?= cmake
FW_HOST_CXX ?= g++
FW_HOST_CC ?= gcc
FW_FUZZ_CXX ?= clang++
FW_FUZZ_RUNS ?= 1000000
FW_JOBS ?= 2

FW_BUILD := build/firmware
FW_SRC := firmware/src
FW_HOST_DIR := tests/firmware/host
FW_LOGIC := app.cpp cobs.cpp command.cpp crc16.cpp frame.cpp safety.cpp settings.cpp sine_table.cpp synth.cpp
FW_LOGIC_SRC := $(addprefix $(FW_SRC)/,$(FW_LOGIC))
FW_HEADERS := $(wildcard $(FW_SRC)/*.h) $(wildcard $(FW_HOST_DIR)/*.h)
FW_HOST_FLAGS := -std=c++14 -O1 -g -Wall -Wextra -Werror -I$(FW_SRC) -I$(FW_HOST_DIR)

FW_ELF := $(FW_BUILD)/avr/ubot_fw.elf
FW_FLOAT_ELF := $(FW_BUILD)/avr/float_ref.elf
FW_TESTS := $(FW_BUILD)/host/ubot_fw_tests
FW_FUZZ := $(FW_BUILD)/host/ubot_fw_fuzz
FW_EMU := $(FW_BUILD)/ubot_emu

.PHONY: firmware-build firmware-test firmware-bench firmware-clean firmware-avr

firmware-build: firmware-avr $(FW_TESTS) $(FW_FUZZ) $(FW_EMU)

firmware-avr:
	@mkdir -p $(FW_BUILD)/avr
	$(FW_CMAKE) -S firmware -B $(FW_BUILD)/avr -DCMAKE_TOOLCHAIN_FILE=$(abspath firmware/cmake/avr-gcc.cmake) \
	  -DCMAKE_BUILD_TYPE=MinSizeRel > $(FW_BUILD)/avr/configure.log || (cat $(FW_BUILD)/avr/configure.log; false)
	$(FW_CMAKE) --build $(FW_BUILD)/avr -j$(FW_JOBS)

$(FW_TESTS): $(FW_LOGIC_SRC) $(FW_HOST_DIR)/hal_host.cpp $(FW_HOST_DIR)/test_firmware.cpp $(FW_HEADERS)
	@mkdir -p $(dir $@)
	$(FW_HOST_CXX) $(FW_HOST_FLAGS) $(FW_LOGIC_SRC) $(FW_HOST_DIR)/hal_host.cpp $(FW_HOST_DIR)/test_firmware.cpp \
	  -o $@ -lgtest -lgtest_main -lpthread

# Coverage (and its costly compare tracing) only on the firmware logic; the
# harness and hal_host get the sanitizers but no coverage instrumentation.
FW_FUZZ_FLAGS := -std=c++14 -O2 -g -I$(FW_SRC) -I$(FW_HOST_DIR) -fsanitize=address,undefined -fno-sanitize-recover=undefined
$(FW_FUZZ): $(FW_LOGIC_SRC) $(FW_HOST_DIR)/hal_host.cpp $(FW_HOST_DIR)/fuzz_frames.cpp $(FW_HEADERS)
	@mkdir -p $(FW_BUILD)/host/fuzz-obj
	set -e; for f in $(FW_LOGIC); do \
	  $(FW_FUZZ_CXX) $(FW_FUZZ_FLAGS) -fsanitize=fuzzer-no-link -fno-sanitize-coverage=trace-cmp -c $(FW_SRC)/$$f -o $(FW_BUILD)/host/fuzz-obj/$$f.o; done
	$(FW_FUZZ_CXX) $(FW_FUZZ_FLAGS) -c $(FW_HOST_DIR)/hal_host.cpp -o $(FW_BUILD)/host/fuzz-obj/hal_host.o
	$(FW_FUZZ_CXX) $(FW_FUZZ_FLAGS) -c $(FW_HOST_DIR)/fuzz_frames.cpp -o $(FW_BUILD)/host/fuzz-obj/fuzz_frames.o
	$(FW_FUZZ_CXX) $(FW_FUZZ_FLAGS) -fsanitize=fuzzer $(FW_BUILD)/host/fuzz-obj/*.o -o $@

$(FW_EMU): firmware/emu/ubot_emu.c
	@mkdir -p $(dir $@)
	$(FW_HOST_CC) -std=gnu11 -O2 -Wall -Wextra -Werror -I/usr/include/simavr $< -o $@ \
	  -lsimavr -lutil -lpthread

firmware-test: firmware-build
	$(FW_TESTS) --gtest_brief=1
	@mkdir -p $(FW_BUILD)/fuzz-corpus
	@echo "fuzzing $(FW_FUZZ_RUNS) inputs (log: $(FW_BUILD)/fuzz.log)"
	@$(FW_FUZZ) -runs=$(FW_FUZZ_RUNS) -seed=1 -max_len=512 -print_final_stats=1 -artifact_prefix=$(FW_BUILD)/ \
	  $(FW_BUILD)/fuzz-corpus > $(FW_BUILD)/fuzz.log 2>&1 || (tail -n 60 $(FW_BUILD)/fuzz.log; false)
	@grep -E "^Done|number_of_executed_units|average_exec_per_sec" $(FW_BUILD)/fuzz.log
	UBOT_FIRMWARE_BUILD=$(FW_BUILD) $(PY) -m pytest -q tests/firmware

firmware-bench: firmware-build
	UBOT_FIRMWARE_BUILD=$(FW_BUILD) $(PY) bench/firmware/run_bench.py

firmware-clean:
	rm -rf $(FW_BUILD)

ifneq ($(words $(MAKEFILE_LIST)),1)
.DEFAULT_GOAL := $(FW_SAVED_DEFAULT_GOAL)
endif
