# Google Benchmark programs, one folder per area.
foreach(area nn replay uavbs dqn)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt AND NOT area IN_LIST MARL_EXCLUDE)
    add_subdirectory(${area})
  endif()
endforeach()
