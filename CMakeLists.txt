cmake_minimum_required(VERSION 3.18)
project(ubot LANGUAGES CXX VERSION 0.1.0)

# One tree builds the standalone C++ core, its Python bindings (when scikit-build-core
# drives the build) and the C++ tests (ctest). The firmware has its own toolchain and
# is built from firmware/ (see firmware/firmware.mk).
option(UBOT_BUILD_PYTHON "Build the ubot._core Python extension" OFF)
include(CTest)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

add_subdirectory(cpp_core)
