# C++ benchmarks (Google Benchmark): the fused observer pass and the other dynamics terms
# against Orocos KDL. See README.md in this folder for what is measured and how to run it.
find_package(benchmark REQUIRED)

# The benchmark reuses the test build's allocation counter (tests/cpp/alloc_guard.cpp, which
# interposes malloc) to report allocations per call next to each timing.
add_executable(safereflex_bench_dynamics
  bench_dynamics.cpp
  ${PROJECT_SOURCE_DIR}/tests/cpp/alloc_guard.cpp)
target_include_directories(safereflex_bench_dynamics PRIVATE ${PROJECT_SOURCE_DIR}/tests/cpp)
target_link_libraries(safereflex_bench_dynamics PRIVATE safereflex::safereflex benchmark::benchmark)
target_compile_definitions(safereflex_bench_dynamics PRIVATE
  SAFEREFLEX_MODEL_SOURCE_DIR="${SAFEREFLEX_MODEL_SOURCE_DIR}"
  SAFEREFLEX_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
target_compile_options(safereflex_bench_dynamics PRIVATE -Wall -Wextra -Wpedantic)
