# GoogleTest suites, one executable per area; every TEST is its own ctest entry.
add_subdirectory(framework)
foreach(area replay nn uavbs dqn)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt AND NOT area IN_LIST MARL_EXCLUDE)
    add_subdirectory(${area})
  endif()
endforeach()
