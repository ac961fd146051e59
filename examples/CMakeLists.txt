# examples/: a controller built against the INSTALLED safereflex package, as a user's
# project would be:
#   cmake -S examples -B build/embed -DCMAKE_PREFIX_PATH=<prefix>
#   cmake --build build/embed && build/embed/embed_in_controller <prefix>/share/safereflex/models 5
cmake_minimum_required(VERSION 3.18)
project(safereflex_embed_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(safereflex 0.1 REQUIRED)
add_executable(embed_in_controller embed_in_controller.cpp)
target_link_libraries(embed_in_controller PRIVATE safereflex::safereflex)
