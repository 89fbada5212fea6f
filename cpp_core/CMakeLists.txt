find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.9 REQUIRED)

# The standalone library: no pybind11 inside (bindings/ wraps it).
add_library(ubot_core STATIC
  src/axis_at_fixed_f.cpp
  src/fourier_series.cpp
  src/free_frequency_solver.cpp
  src/gp_model.cpp
  src/heading_solver.cpp
  src/mismatch_model.cpp
  src/spectral_axis.cpp
)
target_include_directories(ubot_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ubot_core PUBLIC Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(ubot_core PRIVATE -Wall -Wextra)

# The GP sums are exp-bound: Eigen's vectorised exp is ~6x faster with AVX2 than with the
# x86-64 baseline (SSE2). The package is compiled on the machine that runs it, so build
# for that machine unless told otherwise.
option(UBOT_NATIVE "Compile the core for this machine's CPU (-march=native)" ON)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native UBOT_HAS_MARCH_NATIVE)
if(UBOT_NATIVE AND UBOT_HAS_MARCH_NATIVE)
  target_compile_options(ubot_core PUBLIC -march=native)
endif()

# The controller binary speaks the firmware's protocol: it reuses the firmware's own
# framing sources (plain C++14, no avr/ includes) and its one protocol table.
set(UBOT_FIRMWARE_SRC ${PROJECT_SOURCE_DIR}/firmware/src)
add_executable(ubot-controller apps/ubot_controller.cpp ${UBOT_FIRMWARE_SRC}/cobs.cpp ${UBOT_FIRMWARE_SRC}/crc16.cpp)
target_include_directories(ubot-controller PRIVATE ${UBOT_FIRMWARE_SRC})
target_link_libraries(ubot-controller PRIVATE ubot_core)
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
  pybind11_add_module(_core bindings/module.cpp bindings/bind_io.cpp bindings/bind_model.cpp bindings/bind_solver.cpp)
  target_link_libraries(_core PRIVATE ubot_core)
  target_compile_definitions(_core PRIVATE UBOT_VERSION="${PROJECT_VERSION}")
  install(TARGETS _core LIBRARY DESTINATION ubot)
endif()

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  add_executable(ubot_core_tests tests/test_gp_model.cpp tests/test_model_loading.cpp tests/test_solver.cpp)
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
