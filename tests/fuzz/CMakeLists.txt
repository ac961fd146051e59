# libFuzzer targets for safereflex (docs/fuzzing.md): a standalone CMake project that builds the
# library from the repository root with coverage instrumentation plus ASan + UBSan, and one fuzzer
# executable per target. Needs clang (Debian 12: `apt-get install clang`, which brings libFuzzer in
# libclang-rt-14-dev).
#
#   cmake -S tests/fuzz -B build/fuzz -DCMAKE_CXX_COMPILER=clang++
#   cmake --build build/fuzz -j2
#   build/fuzz/fuzz_urdf -max_total_time=20 <work corpus dir> tests/fuzz/corpus/fuzz_urdf ...
#
# scripts/fuzz.sh does all of this for every target (and the atheris harness of the Python layer).
cmake_minimum_required(VERSION 3.18)
project(safereflex_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

get_filename_component(SAFEREFLEX_REPO "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)

# Optimised with debug info, and without NDEBUG so that Eigen's own bounds and size assertions stay
# armed: an assertion failure is a finding like any sanitizer report. Set before the library's
# project so its "default to Release" does not apply.
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Fuzz CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_FUZZ "-O2 -g" CACHE STRING "Flags of the Fuzz build type")

# Instrument everything compiled here, the library included (the directory's options are inherited
# by add_subdirectory). Sanitizer errors are fatal (-fno-sanitize-recover): libFuzzer then saves
# the input as crash-*.
set(SAFEREFLEX_FUZZ_SANITIZERS "address,undefined" CACHE STRING "sanitizers besides fuzzer coverage")
add_compile_options(-fsanitize=fuzzer-no-link,${SAFEREFLEX_FUZZ_SANITIZERS} -fno-sanitize-recover=all
                    -fno-omit-frame-pointer)
add_link_options(-fsanitize=${SAFEREFLEX_FUZZ_SANITIZERS})

# The library, static (one instrumented image per fuzzer), without its tests and Python module.
set(BUILD_SHARED_LIBS OFF)
set(SAFEREFLEX_BUILD_TESTS OFF CACHE BOOL "" FORCE)
set(SAFEREFLEX_BUILD_PYTHON OFF CACHE BOOL "" FORCE)
set(SAFEREFLEX_BUILD_BENCHES OFF CACHE BOOL "" FORCE)
add_subdirectory(${SAFEREFLEX_REPO} safereflex EXCLUDE_FROM_ALL)

# fuzz_urdf parses the input itself too (to choose base and tip links): it needs urdfdom directly.
find_package(urdfdom REQUIRED)
find_package(console_bridge REQUIRED)

# Until drive_parameters.hpp declares a string entry point, fuzz_drive_file writes every input to
# a temporary file and calls the path-taking loader.
file(READ "${SAFEREFLEX_REPO}/cpp/include/safereflex/model/drive_parameters.hpp" _drive_header)
string(FIND "${_drive_header}" "drive_file_from_string" _has_string_entry)

set(SAFEREFLEX_FUZZ_TARGETS fuzz_urdf fuzz_drive_file fuzz_rigid_tick fuzz_elastic_tick)
foreach(target IN LISTS SAFEREFLEX_FUZZ_TARGETS)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE safereflex::safereflex)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${target} PRIVATE
    SAFEREFLEX_FUZZ_MODEL_DIR="${SAFEREFLEX_REPO}/python/safereflex/data/models")
endforeach()
target_link_libraries(fuzz_urdf PRIVATE ${urdfdom_LIBRARIES} ${console_bridge_LIBRARIES})
target_include_directories(fuzz_urdf PRIVATE ${urdfdom_INCLUDE_DIRS} ${console_bridge_INCLUDE_DIRS})
if(_has_string_entry GREATER -1)
  target_compile_definitions(fuzz_drive_file PRIVATE SAFEREFLEX_FUZZ_DRIVE_FROM_STRING=1)
endif()
