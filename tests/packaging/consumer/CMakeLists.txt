# A tiny controller-like project built against the installed safereflex package.
cmake_minimum_required(VERSION 3.18)
project(safereflex_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(safereflex 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE safereflex::safereflex)
