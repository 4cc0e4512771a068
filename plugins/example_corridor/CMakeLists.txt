# A plugin is a MODULE library linked against libmarl.so, or against libmarl_core.so alone when
# it adds scenarios only, as this one does: then the Python package loads it too
# (marlcpp.load_plugin), without libtorch. `marl --plugin PATH` loads it.
# This file builds it inside marl's tree and on its own against an installed marl:
#   cmake -S plugins/example_corridor -B build-corridor -DCMAKE_PREFIX_PATH=PREFIX
cmake_minimum_required(VERSION 3.25)
project(marl_example_corridor LANGUAGES CXX)
if(PROJECT_IS_TOP_LEVEL)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  find_package(marl 0.1 REQUIRED)
endif()

add_library(marl_example_corridor MODULE corridor.cc)
target_link_libraries(marl_example_corridor PRIVATE marl::core)
set_target_properties(marl_example_corridor PROPERTIES
  OUTPUT_NAME marl_example_corridor
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/plugins)
