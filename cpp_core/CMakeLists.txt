find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_library(ubot_core STATIC
  src/gp_model.cpp
)
target_include_directories(ubot_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ubot_core PUBLIC Eigen3::Eigen)
target_compile_options(ubot_core PRIVATE -Wall -Wextra)

if(UBOT_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core bindings/module.cpp bindings/bind_gp.cpp)
  target_link_libraries(_core PRIVATE ubot_core)
  install(TARGETS _core LIBRARY DESTINATION ubot)
endif()

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  add_executable(ubot_core_tests tests/test_gp_model.cpp)
  target_link_libraries(ubot_core_tests PRIVATE ubot_core GTest::gtest_main)
  include(GoogleTest)
  gtest_discover_tests(ubot_core_tests)
endif()
