# Each dependency missing gives one message naming the package that provides it.
macro(ubot_require pkg debian)
  find_package(${pkg} ${ARGN} QUIET)
  if(NOT ${pkg}_FOUND)
    message(FATAL_ERROR "ubot: ${pkg} not found. On Debian/Ubuntu: sudo apt-get install ${debian} "
                        "(elsewhere install it and set ${pkg}_DIR to the folder holding its CMake config)")
  endif()
endmacro()
ubot_require(Eigen3 libeigen3-dev 3.3 NO_MODULE)
ubot_require(nlohmann_json nlohmann-json3-dev 3.9)

# The standalone library: no pybind11 inside (bindings/ wraps it).
add_library(ubot_core STATIC
  src/axis_at_fixed_f.cpp
  src/bidiagonal.cpp
  src/circle_gp.cpp
  src/fourier_series.cpp
  src/free_frequency_solver.cpp
  src/gp_model.cpp
  src/heading_solver.cpp
  src/mismatch_model.cpp
  src/rolling_mean.cpp
  src/spectral_axis.cpp
  src/prior_mean.cpp src/mpc.cpp src/mpc_model.cpp src/mpc_cold_start.cpp src/mpc_barrier.cpp src/mpc_route.cpp
  src/multibot.cpp
)
target_include_directories(ubot_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ubot_core PUBLIC Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(ubot_core PRIVATE -Wall -Wextra)

# Portable by default: a wheel or an sdist build runs on any x86-64 (or other) CPU.
# UBOT_NATIVE=ON tunes for the building machine (-march=native: Eigen's vectorised exp, the
# cost of the version-1 model's GP sums, is ~6x faster with AVX2); `make setup` turns it on
# for the local install. Applied PRIVATE to ubot's own targets (ubot_tune), never passed on
# to whoever links ubot_core.
option(UBOT_NATIVE "Compile ubot's targets for this machine's CPU (-march=native)" OFF)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native UBOT_HAS_MARCH_NATIVE)
function(ubot_tune target)
  if(UBOT_NATIVE AND UBOT_HAS_MARCH_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
endfunction()
ubot_tune(ubot_core)

# The controller binary speaks the firmware's protocol through the firmware's own wire
# library (firmware/ubot_fw/src/wire: COBS, CRC-16, frames, protocol_defs.h), the one the
# firmware, its host tests and its fuzzer link too. --version prints the project's version and commit.
add_subdirectory(${PROJECT_SOURCE_DIR}/firmware/ubot_fw/src/wire ${CMAKE_CURRENT_BINARY_DIR}/ubot_wire)
add_executable(ubot-controller apps/ubot_controller.cpp apps/controller/args.cpp apps/controller/command_log.cpp
               apps/controller/link.cpp apps/controller/reference.cpp)
target_include_directories(ubot-controller PRIVATE apps)
target_link_libraries(ubot-controller PRIVATE ubot_core ubot_wire)
target_compile_options(ubot-controller PRIVATE -Wall -Wextra)
ubot_tune(ubot-controller)
target_compile_definitions(ubot-controller PRIVATE UBOT_VERSION="${PROJECT_VERSION}" UBOT_GIT_COMMIT="${UBOT_GIT_COMMIT}")
if(UBOT_BUILD_PYTHON AND DEFINED SKBUILD_SCRIPTS_DIR)
  install(TARGETS ubot-controller RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR})
endif()

# Sanitised build for the tests (make test builds it beside the plain one).
option(UBOT_SANITIZE "Build the core and its tests with ASan and UBSan" OFF)
if(UBOT_SANITIZE)
  target_compile_options(ubot_core PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(ubot_core PUBLIC -fsanitize=address,undefined)
endif()

if(UBOT_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core bindings/module.cpp bindings/bind_io.cpp bindings/bind_learn.cpp bindings/bind_model.cpp bindings/bind_mpc.cpp bindings/bind_multibot.cpp
                    bindings/bind_solver.cpp)
  target_link_libraries(_core PRIVATE ubot_core)
  ubot_tune(_core)
  target_compile_definitions(_core PRIVATE UBOT_VERSION="${PROJECT_VERSION}" UBOT_GIT_COMMIT="${UBOT_GIT_COMMIT}")
  install(TARGETS _core LIBRARY DESTINATION ubot)
endif()

if(BUILD_TESTING)
  ubot_require(GTest libgtest-dev)
  add_executable(ubot_core_tests tests/test_bidiagonal.cpp tests/test_circle_gp.cpp tests/test_gp_model.cpp tests/test_model_loading.cpp tests/test_mpc.cpp tests/test_multibot.cpp
                 tests/test_solver.cpp tests/test_spectral_prior.cpp tests/test_rolling_mean.cpp)
  target_link_libraries(ubot_core_tests PRIVATE ubot_core GTest::gtest_main nlohmann_json::nlohmann_json)
  include(GoogleTest)
  gtest_discover_tests(ubot_core_tests DISCOVERY_TIMEOUT 60)

  # The Python parity suite (scikit-learn against the core) runs from the same ctest.
  set(UBOT_PYTHON "" CACHE FILEPATH "Python with ubot installed, for the parity tests")
  if(UBOT_PYTHON AND NOT UBOT_SANITIZE)
    add_test(NAME python_core_parity
             COMMAND ${UBOT_PYTHON} -m pytest -q -p no:cacheprovider tests/python/test_core_parity.py
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  endif()
endif()
