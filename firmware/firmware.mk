# firmware/firmware.mk - build and test of the ubot coil-driver firmware.
# Included by the top-level Makefile (paths are relative to the repo root);
# also usable alone: make -f firmware/firmware.mk PY=.venv/bin/python firmware-test
#
# firmware-build  AVR firmware (.elf/.hex) and float reference via CMake + the
#                 AVR toolchain file, host unit tests and libFuzzer target via
#                 CMake, and the simavr-based emulator, all under build/firmware/
# firmware-test   host unit tests, fuzzer (FW_FUZZ_RUNS inputs), pytest tests/firmware
# firmware-bench  cycle/latency/size table (bench/firmware/run_bench.py)
# firmware-clean  remove build/firmware
# flash           PORT=/dev/ttyACM0: write the built .hex with avrdude (DRY_RUN=1: print only)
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
# avr-libc's headers: the emulator reads the chip's register map from them
# (-idirafter, so the host's own headers win everywhere else).
FW_AVR_INCLUDE ?= /usr/lib/avr/include

FW_BUILD := build/firmware
FW_ELF := $(FW_BUILD)/avr/ubot_fw.elf
FW_FLOAT_ELF := $(FW_BUILD)/avr/float_ref.elf
FW_TESTS := $(FW_BUILD)/host/ubot_fw_tests
FW_FUZZ := $(FW_BUILD)/fuzz/ubot_fw_fuzz
FW_EMU := $(FW_BUILD)/ubot_emu
FW_EMU_SRC := $(wildcard firmware/emu/*.c)
FW_SRC := firmware/ubot_fw/src
FW_EMU_DEPS := $(FW_EMU_SRC) $(wildcard firmware/emu/*.h) $(FW_SRC)/pins.h

.PHONY: firmware-build firmware-test firmware-bench firmware-clean firmware-avr firmware-host firmware-fuzz \
        firmware-sketch flash

firmware-build: firmware-avr firmware-sketch firmware-host firmware-fuzz $(FW_EMU)

# One CMake configure per build tree (the cache decides on later runs).
# $(1) = build dir, $(2) = source dir, $(3) = extra configure arguments.
define fw_cmake
	@mkdir -p $(1)
	@test -f $(1)/CMakeCache.txt || $(FW_CMAKE) -S $(2) -B $(1) $(3) > $(1)/configure.log 2>&1 || (cat $(1)/configure.log; false)
	$(FW_CMAKE) --build $(1) -j$(FW_JOBS)
endef

# AVR firmware and the float reference (firmware/CMakeLists.txt, avr-gcc toolchain).
firmware-avr:
	$(call fw_cmake,$(FW_BUILD)/avr,firmware,-DCMAKE_TOOLCHAIN_FILE=$(abspath firmware/cmake/avr-gcc.cmake) -DCMAKE_BUILD_TYPE=MinSizeRel)

# The Arduino sketch firmware/ubot_fw built the way the Arduino IDE 2 builds it (the
# recipes of Debian's Arduino AVR core; arduino-cli is not used): build/firmware/sketch.
# The core needs DECIMAL_DIG, which Debian's gcc-avr 5.4 lacks in C++ (the IDE's 7.3 has it).
FW_ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr
firmware-sketch:
	@python3 firmware/tools/arduino_build.py firmware/ubot_fw $(FW_BUILD)/sketch --hardware $(FW_ARDUINO_AVR) \
	  --build-property compiler.cpp.extra_flags=-DDECIMAL_DIG=__DECIMAL_DIG__ > $(FW_BUILD)/sketch.log 2>&1 \
	  || (cat $(FW_BUILD)/sketch.log; false)
	@grep -E "^Sketch uses|^Global variables" $(FW_BUILD)/sketch.log

# Host unit tests and the libFuzzer target (tests/firmware/host/CMakeLists.txt).
firmware-host:
	$(call fw_cmake,$(FW_BUILD)/host,tests/firmware/host,-DCMAKE_CXX_COMPILER=$(FW_HOST_CXX))

firmware-fuzz:
	$(call fw_cmake,$(FW_BUILD)/fuzz,tests/firmware/host,-DCMAKE_CXX_COMPILER=$(FW_FUZZ_CXX) -DUBOT_FW_FUZZ=ON)

$(FW_EMU): $(FW_EMU_DEPS)
	@mkdir -p $(dir $@)
	$(FW_HOST_CC) -std=gnu11 -O2 -Wall -Wextra -Werror -I/usr/include/simavr -I$(FW_SRC) -idirafter $(FW_AVR_INCLUDE) \
	  $(FW_EMU_SRC) -o $@ -lsimavr -lutil -lpthread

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

# Flash the built firmware over the Mega's USB port with avrdude (the bootloader's
# protocol and speed, as the Arduino IDE uploads it):  make flash PORT=/dev/ttyACM0
# DRY_RUN=1 only prints the command; FLASH_HEX picks another image (e.g. the sketch build,
# $(FW_BUILD)/sketch/ubot_fw.ino.hex).
AVRDUDE ?= avrdude
FLASH_HEX ?= $(FW_BUILD)/avr/ubot_fw.hex
FLASH_CMD = $(AVRDUDE) -p atmega2560 -c wiring -P $(PORT) -b 115200 -D -U flash:w:$(FLASH_HEX):i
flash:
	@if [ -z "$(PORT)" ]; then echo "make flash: error: give the serial port, e.g. make flash PORT=/dev/ttyACM0" >&2; exit 2; fi
	@if [ -z "$(DRY_RUN)" ]; then $(MAKE) --no-print-directory -f $(firstword $(MAKEFILE_LIST)) firmware-avr >/dev/null; fi
	@echo "$(FLASH_CMD)"
	@if [ -n "$(DRY_RUN)" ]; then exit 0; fi; \
	if ! command -v $(AVRDUDE) >/dev/null 2>&1; then \
	  echo "make flash: error: $(AVRDUDE) not found (Debian: apt-get install avrdude); run the command above" >&2; exit 2; fi; \
	$(FLASH_CMD)

ifneq ($(words $(MAKEFILE_LIST)),1)
.DEFAULT_GOAL := $(FW_SAVED_DEFAULT_GOAL)
endif
