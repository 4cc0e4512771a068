# A plugin is a MODULE library linked against libmarl.so; `marl --plugin PATH` loads it.
add_library(marl_example_corridor MODULE corridor.cc)
target_link_libraries(marl_example_corridor PRIVATE marl)
set_target_properties(marl_example_corridor PROPERTIES
  OUTPUT_NAME marl_example_corridor
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/plugins)
