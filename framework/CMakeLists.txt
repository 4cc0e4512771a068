marl_add_component(marl_framework_core SOURCES
  core/env.cc core/io.cc core/registry.cc core/plugin.cc
  config/value.cc config/params.cc config/loader.cc
  train/experiment.cc train/table_file.cc train/progress.cc train/trainer.cc
  cli/commands.cc cli/check_env.cc)
foreach(part replay nn)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt AND NOT part IN_LIST MARL_EXCLUDE)
    add_subdirectory(${part})
  endif()
endforeach()
if(TARGET marl_nn)
  target_compile_definitions(marl_framework_core PRIVATE MARL_HAVE_NN_THREADS=1)
endif()
