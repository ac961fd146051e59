# safereflex: collision detection and safe reaction for robot arms (De Luca et al., IROS 2006).
#
# One CMake project builds two things:
#  - the C++ library `safereflex::safereflex` (installed with a package config, so a controller
#    project can `find_package(safereflex)`), plus its GoogleTest suite when SAFEREFLEX_BUILD_TESTS;
#  - the Python extension `safereflex._core`, when built by scikit-build-core (`pip install .`).
cmake_minimum_required(VERSION 3.18)
project(safereflex VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SAFEREFLEX_BUILD_TESTS "Build the C++ tests (GoogleTest)" OFF)
if(SKBUILD)
  set(SAFEREFLEX_IN_WHEEL ON)
else()
  set(SAFEREFLEX_IN_WHEEL OFF)
endif()
option(SAFEREFLEX_BUILD_PYTHON "Build the Python extension module" ${SAFEREFLEX_IN_WHEEL})
# The installed C++ library is shared; inside the Python wheel it is linked statically into _core.
if(NOT SAFEREFLEX_IN_WHEEL)
  option(BUILD_SHARED_LIBS "Build the C++ library as a shared library" ON)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# Sanitizer build of the library and its tests, e.g. -DSAFEREFLEX_SANITIZE=address,undefined
# (the CI runs the C++ tests so) or =thread. Any sanitizer error aborts the test. Whatever the
# build type, such a build has line tables only (-g1: reports still name file:line) and compiles
# the tests at -O1 (the Eigen-heavy test files compile in a quarter of the time -O2 -g takes) but
# the library at -O2 (its loops are what the long tests spend their time in); the CI compiles it
# with clang.
set(SAFEREFLEX_SANITIZE "" CACHE STRING "Comma-separated -fsanitize= list for a sanitizer build (empty: none)")
if(SAFEREFLEX_SANITIZE)
  add_compile_options(-fsanitize=${SAFEREFLEX_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all -O1 -g1)
  add_link_options(-fsanitize=${SAFEREFLEX_SANITIZE})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(orocos_kdl REQUIRED)
find_package(urdfdom REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(assimp REQUIRED)  # collision meshes (collision_geometry.cpp says why Assimp)

# --- the C++ library -----------------------------------------------------------------------
set(SAFEREFLEX_MODEL_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/python/safereflex/data/models")
set(SAFEREFLEX_MODEL_INSTALL_DIR "${CMAKE_INSTALL_FULL_DATADIR}/safereflex/models")

file(GLOB_RECURSE SAFEREFLEX_SOURCES CONFIGURE_DEPENDS cpp/src/*.cpp)
add_library(safereflex ${SAFEREFLEX_SOURCES})
add_library(safereflex::safereflex ALIAS safereflex)
set_target_properties(safereflex PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(safereflex PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  ${orocos_kdl_INCLUDE_DIRS})
target_link_libraries(safereflex
  PUBLIC Eigen3::Eigen ${orocos_kdl_LIBRARIES}
  PRIVATE urdfdom::urdfdom_model tomlplusplus::tomlplusplus assimp::assimp)
target_compile_definitions(safereflex PRIVATE
  SAFEREFLEX_MODEL_INSTALL_DIR="${SAFEREFLEX_MODEL_INSTALL_DIR}")
target_compile_options(safereflex PRIVATE -Wall -Wextra -Wpedantic)
if(SAFEREFLEX_SANITIZE)
  target_compile_options(safereflex PRIVATE -O2)  # after the -O1 above: the library's loops at -O2
endif()

# --- install + package config (not for the Python wheel, which links the library statically) --
if(NOT SAFEREFLEX_IN_WHEEL)
  install(TARGETS safereflex EXPORT safereflexTargets
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY cpp/include/safereflex DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(DIRECTORY ${SAFEREFLEX_MODEL_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_DATADIR}/safereflex/models)
  install(EXPORT safereflexTargets NAMESPACE safereflex::
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/safereflex)
  configure_package_config_file(cmake/safereflexConfig.cmake.in
    ${CMAKE_CURRENT_BINARY_DIR}/safereflexConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/safereflex)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/safereflexConfigVersion.cmake
    COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/safereflexConfig.cmake
    ${CMAKE_CURRENT_BINARY_DIR}/safereflexConfigVersion.cmake
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/safereflex)
endif()

# --- tests ------------------------------------------------------------------------------------
if(SAFEREFLEX_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()

# --- benchmarks (Google Benchmark) ------------------------------------------------------------
option(SAFEREFLEX_BUILD_BENCHES "Build the C++ benchmarks (Google Benchmark)" OFF)
if(SAFEREFLEX_BUILD_BENCHES)
  add_subdirectory(benches)
endif()

# --- Python extension -------------------------------------------------------------------------
if(SAFEREFLEX_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB SAFEREFLEX_BINDINGS CONFIGURE_DEPENDS python/bindings/*.cpp)
  pybind11_add_module(_core ${SAFEREFLEX_BINDINGS})
  target_link_libraries(_core PRIVATE safereflex)
  install(TARGETS _core DESTINATION safereflex)
endif()
