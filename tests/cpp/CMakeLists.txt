# C++ tests (GoogleTest), one file per header, named like it. Run with ctest.
find_package(GTest REQUIRED)

# Test-build allocation guard: counts every malloc (and so every operator new) while a guard is armed.
add_library(alloc_guard STATIC alloc_guard.cpp)
target_include_directories(alloc_guard PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

file(GLOB SAFEREFLEX_TEST_SOURCES CONFIGURE_DEPENDS test_*.cpp)
list(REMOVE_ITEM SAFEREFLEX_TEST_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_threads.cpp)
add_executable(safereflex_tests ${SAFEREFLEX_TEST_SOURCES})
target_link_libraries(safereflex_tests PRIVATE safereflex alloc_guard GTest::gtest_main)
target_compile_definitions(safereflex_tests PRIVATE
  SAFEREFLEX_MODEL_SOURCE_DIR="${SAFEREFLEX_MODEL_SOURCE_DIR}"
  SAFEREFLEX_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
include(GoogleTest)
gtest_discover_tests(safereflex_tests DISCOVERY_TIMEOUT 60)

# The threading test on its own, so the ThreadSanitizer build in CI compiles only the library and it.
add_executable(safereflex_thread_tests test_threads.cpp)
target_link_libraries(safereflex_thread_tests PRIVATE safereflex GTest::gtest_main)
target_compile_definitions(safereflex_thread_tests PRIVATE
  SAFEREFLEX_MODEL_SOURCE_DIR="${SAFEREFLEX_MODEL_SOURCE_DIR}"
  SAFEREFLEX_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
gtest_discover_tests(safereflex_thread_tests DISCOVERY_TIMEOUT 60)

# The 10^7-tick soak (soak.cpp), not a ctest test: scripts/quickstart.sh test runs it as its own step.
add_executable(safereflex_soak soak.cpp)
target_link_libraries(safereflex_soak PRIVATE safereflex alloc_guard)
target_compile_definitions(safereflex_soak PRIVATE
  SAFEREFLEX_MODEL_SOURCE_DIR="${SAFEREFLEX_MODEL_SOURCE_DIR}"
  SAFEREFLEX_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
