# One folder per scenario: its code, its registration, its README.
add_subdirectory(matrix_game)
add_subdirectory(cartpole)
add_subdirectory(chain_maxbias)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/uavbs/CMakeLists.txt AND NOT uavbs IN_LIST MARL_EXCLUDE)
  add_subdirectory(uavbs)
endif()
