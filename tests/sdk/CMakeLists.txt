# The SDK: install this build into a scratch prefix, build plugins/example_corridor on its own
# against it (find_package(marl), marl::marl), and load the plugin into the installed marl.
add_test(NAME Sdk.OutOfTreePluginBuildsAgainstAnInstalledPrefix
  COMMAND ${CMAKE_COMMAND} -E env OMP_WAIT_POLICY=PASSIVE
          bash ${CMAKE_CURRENT_SOURCE_DIR}/out_of_tree_plugin.sh ${CMAKE_BINARY_DIR} ${CMAKE_CXX_COMPILER}
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(Sdk.OutOfTreePluginBuildsAgainstAnInstalledPrefix PROPERTIES LABELS unit TIMEOUT 900)
if(NOT TARGET marl_unit_tests)
  add_custom_target(marl_unit_tests)
endif()
add_dependencies(marl_unit_tests marl marl_cli)
