# ubot_wire: the wire format of docs/protocol.md as one library (COBS, CRC-16,
# frame encode/decode, protocol_defs.h, little-endian field access). Plain C++11,
# no firmware or host dependencies. Linked by the AVR firmware (firmware/CMakeLists.txt,
# which adds its AVR compile options), the host unit tests and the fuzzer
# (tests/firmware/host/CMakeLists.txt) and ubot-controller (cpp_core/CMakeLists.txt).
add_library(ubot_wire STATIC cobs.cpp crc16.cpp frame.cpp)
target_include_directories(ubot_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
