# Firmware build with Debian's AVR toolchain (see cmake/avr-gcc.cmake).
# Targets:
#   ubot_fw     the coil-driver firmware (ubot_fw.elf / .hex)
#   float_ref   reference build for the benchmark: eq. 1 with float sin/cos in
#               loop() and analogWrite/digitalWrite, like the published lab
#               firmware (bench/firmware/float_ref/float_ref.cpp, Arduino core)
cmake_minimum_required(VERSION 3.13)
project(ubot_firmware C CXX ASM)

set(UBOT_REPO_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/..)
set(COMMON_FLAGS -mmcu=${UBOT_MCU} -DF_CPU=${UBOT_F_CPU} -Os -g -Wall -Wextra
    -ffunction-sections -fdata-sections)
set(CXX_ONLY_FLAGS -std=gnu++14 -fno-exceptions -fno-rtti -fno-threadsafe-statics)

# --- the wire library (COBS, CRC, frames, protocol_defs.h), for the AVR -----
add_subdirectory(ubot_fw/src/wire)
target_compile_options(ubot_wire PRIVATE ${COMMON_FLAGS} -Werror ${CXX_ONLY_FLAGS})

# --- firmware ---------------------------------------------------------------
include(ubot_fw/src/sources.cmake)
add_executable(ubot_fw ${UBOT_FW_LOGIC_SOURCES} ${UBOT_FW_SRC_DIR}/hal_avr.cpp ${UBOT_FW_SRC_DIR}/main.cpp
               ${UBOT_FW_SRC_DIR}/synth_isr.S)
target_include_directories(ubot_fw PRIVATE ${UBOT_FW_SRC_DIR})
target_compile_options(ubot_fw PRIVATE ${COMMON_FLAGS} -Werror
  $<$<COMPILE_LANGUAGE:CXX>:${CXX_ONLY_FLAGS}>
  $<$<COMPILE_LANGUAGE:ASM>:-x assembler-with-cpp>)
target_link_options(ubot_fw PRIVATE -mmcu=${UBOT_MCU} -Wl,--gc-sections -Wl,-Map=ubot_fw.map)
target_link_libraries(ubot_fw PRIVATE ubot_wire m)

add_custom_command(TARGET ubot_fw POST_BUILD
  COMMAND ${AVR_OBJCOPY} -O ihex -R .eeprom ubot_fw.elf ubot_fw.hex
  COMMAND ${AVR_SIZE} --format=avr --mcu=${UBOT_MCU} ubot_fw.elf
  COMMAND ${AVR_SIZE} -A ubot_fw.elf > ubot_fw.size.txt
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  COMMENT "ubot_fw.hex and size")

# --- Arduino core (Debian arduino-core-avr) for the float reference ---------
set(ARDUINO_AVR /usr/share/arduino/hardware/arduino/avr CACHE PATH "Arduino AVR core")
if(EXISTS ${ARDUINO_AVR}/cores/arduino/Arduino.h)
  file(GLOB ARDUINO_CORE_SRC ${ARDUINO_AVR}/cores/arduino/*.c ${ARDUINO_AVR}/cores/arduino/*.cpp
       ${ARDUINO_AVR}/cores/arduino/*.S)
  add_library(arduino_core STATIC ${ARDUINO_CORE_SRC})
  target_include_directories(arduino_core PUBLIC ${ARDUINO_AVR}/cores/arduino ${ARDUINO_AVR}/variants/mega)
  # gcc-avr 5.4 lacks DECIMAL_DIG in C++ mode; the core needs it.
  target_compile_options(arduino_core PUBLIC -mmcu=${UBOT_MCU} -DF_CPU=${UBOT_F_CPU} -DARDUINO=10807
    -DARDUINO_AVR_MEGA2560 -DARDUINO_ARCH_AVR -Os -ffunction-sections -fdata-sections -flto
    $<$<COMPILE_LANGUAGE:CXX>:-std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics -DDECIMAL_DIG=__DECIMAL_DIG__>
    $<$<COMPILE_LANGUAGE:ASM>:-x assembler-with-cpp>)
  target_compile_options(arduino_core PRIVATE -w)

  add_executable(float_ref ${UBOT_REPO_ROOT}/bench/firmware/float_ref/float_ref.cpp)
  target_link_libraries(float_ref PRIVATE arduino_core m)
  target_link_options(float_ref PRIVATE -mmcu=${UBOT_MCU} -Os -flto -fuse-linker-plugin -Wl,--gc-sections)
  add_custom_command(TARGET float_ref POST_BUILD
    COMMAND ${AVR_SIZE} -A float_ref.elf > float_ref.size.txt
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
else()
  message(WARNING "Arduino core not found at ${ARDUINO_AVR}: float_ref benchmark build skipped")
endif()
