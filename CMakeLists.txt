cmake_minimum_required(VERSION 3.20)
project(musclerig LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(MUSCLERIG_BUILD_PYTHON "Build the musclerig_native Python module" OFF)
option(MUSCLERIG_BUILD_TESTS "Build the C++ unit tests" ON)
option(MUSCLERIG_BUILD_FUZZ "Build the libFuzzer target over the readers (clang; see native/fuzz)" OFF)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMesh REQUIRED)
find_package(Threads REQUIRED)

# ---- core library: no Python, no Blender ---------------------------------
file(GLOB_RECURSE MUSCLERIG_CORE_SOURCES CONFIGURE_DEPENDS native/src/*.cpp)
add_library(musclerig_core STATIC ${MUSCLERIG_CORE_SOURCES})
target_include_directories(musclerig_core PUBLIC native/include)
target_link_libraries(musclerig_core PUBLIC Eigen3::Eigen OpenMeshCore Threads::Threads)
target_compile_definitions(musclerig_core PUBLIC _USE_MATH_DEFINES)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(musclerig_core PRIVATE -Wall -Wextra -Wpedantic -fno-math-errno)
endif()
# The grid kernels are built once per instruction set and chosen at run time (grid_kernels.h).
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang" AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  set_source_files_properties(native/src/muscle/grid_kernels_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma;-O3")
  set_source_files_properties(native/src/muscle/grid_kernels_avx512.cpp PROPERTIES
    COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx2;-mfma;-O3")
endif()
set_source_files_properties(native/src/muscle/grid_kernels_generic.cpp PROPERTIES COMPILE_OPTIONS "-O3")

# ---- Python module --------------------------------------------------------
if(MUSCLERIG_BUILD_PYTHON)
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB MUSCLERIG_BINDING_SOURCES CONFIGURE_DEPENDS native/python/*.cpp)
  pybind11_add_module(musclerig_native ${MUSCLERIG_BINDING_SOURCES})
  target_link_libraries(musclerig_native PRIVATE musclerig_core)
  # Debian ships OpenMesh as shared libraries only: the wheel carries them beside the module.
  set_target_properties(musclerig_native PROPERTIES INSTALL_RPATH "$ORIGIN" BUILD_WITH_INSTALL_RPATH ON)
  install(TARGETS musclerig_native LIBRARY DESTINATION .)
  install(FILES $<TARGET_FILE:OpenMeshCore> DESTINATION .)
  # The bundled BODY template, for `musclerig skin` on a model file without its template beside it.
  install(FILES samples/newton.tpl samples/newton.jts DESTINATION musclerig/data)
  # The add-on's sources, so `musclerig bake` (and musclerig.blender.load_addon) can run it with the bpy module.
  install(DIRECTORY addon/ DESTINATION musclerig/addon PATTERN "__pycache__" EXCLUDE PATTERN "*.pyc" EXCLUDE)
endif()

# ---- C++ unit tests ---------------------------------------------------------
if(MUSCLERIG_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB_RECURSE MUSCLERIG_TEST_SOURCES CONFIGURE_DEPENDS native/tests/*.cpp)
  add_executable(musclerig_tests ${MUSCLERIG_TEST_SOURCES})
  target_link_libraries(musclerig_tests PRIVATE musclerig_core GTest::gtest GTest::gtest_main)
  target_compile_definitions(musclerig_tests PRIVATE
    MUSCLERIG_SAMPLES_DIR="${CMAKE_CURRENT_SOURCE_DIR}/samples")
  include(GoogleTest)
  gtest_discover_tests(musclerig_tests)
endif()

# ---- fuzzing (make fuzz) ------------------------------------------------------
if(MUSCLERIG_BUILD_FUZZ)
  set(MUSCLERIG_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined)
  target_compile_options(musclerig_core PRIVATE ${MUSCLERIG_SANITIZERS} -fsanitize=fuzzer-no-link)
  add_executable(fuzz_inputs native/fuzz/fuzz_inputs.cpp)
  target_link_libraries(fuzz_inputs PRIVATE musclerig_core)
  target_compile_options(fuzz_inputs PRIVATE ${MUSCLERIG_SANITIZERS} -fsanitize=fuzzer)
  target_link_options(fuzz_inputs PRIVATE ${MUSCLERIG_SANITIZERS} -fsanitize=fuzzer)
endif()
