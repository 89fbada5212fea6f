# The firmware's logic modules: plain C++ with no avr/ includes, built for the
# AVR (firmware/CMakeLists.txt, with hal_avr.cpp, synth_isr.S and main.cpp) and
# for the host (tests/firmware/host/CMakeLists.txt, with hal_host.cpp). The wire
# format is the separate ubot_wire library (wire/). The Arduino IDE compiles the
# same files: everything in the sketch folder's src/.
set(UBOT_FW_SRC_DIR ${CMAKE_CURRENT_LIST_DIR})
set(UBOT_FW_LOGIC_SOURCES
  ${UBOT_FW_SRC_DIR}/app.cpp
  ${UBOT_FW_SRC_DIR}/clock.cpp
  ${UBOT_FW_SRC_DIR}/command.cpp
  ${UBOT_FW_SRC_DIR}/errors.cpp
  ${UBOT_FW_SRC_DIR}/protocol.cpp
  ${UBOT_FW_SRC_DIR}/report.cpp
  ${UBOT_FW_SRC_DIR}/safety.cpp
  ${UBOT_FW_SRC_DIR}/settings.cpp
  ${UBOT_FW_SRC_DIR}/sine_table.cpp
  ${UBOT_FW_SRC_DIR}/synth.cpp)
