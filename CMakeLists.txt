cmake_minimum_required(VERSION 3.18)
# One version, pyproject.toml's: scikit-build-core passes it in; a plain CMake build reads it.
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(UBOT_VERSION_FROM_PYPROJECT ${SKBUILD_PROJECT_VERSION})
else()
  file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml UBOT_VERSION_LINE REGEX "^version *= *\"[^\"]+\"" LIMIT_COUNT 1)
  string(REGEX REPLACE "^version *= *\"([^\"]+)\".*" "\\1" UBOT_VERSION_FROM_PYPROJECT "${UBOT_VERSION_LINE}")
endif()
project(ubot LANGUAGES CXX VERSION ${UBOT_VERSION_FROM_PYPROJECT})

# The commit the build came from (reports name it); "unknown" outside a git checkout.
set(UBOT_GIT_COMMIT "unknown")
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/.git)
  execute_process(COMMAND ${GIT_EXECUTABLE} describe --always --dirty --abbrev=12
                  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} OUTPUT_VARIABLE UBOT_GIT_DESCRIBE
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE UBOT_GIT_RC)
  if(UBOT_GIT_RC EQUAL 0 AND UBOT_GIT_DESCRIBE)
    set(UBOT_GIT_COMMIT ${UBOT_GIT_DESCRIBE})
  endif()
endif()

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
