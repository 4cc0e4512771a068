# Install rules and the exported package (marlConfig.cmake, marlConfigVersion.cmake,
# marlTargets.cmake). An installed prefix holds:
#   bin/marl                       the command line (finds lib/libmarl.so through its RPATH)
#   lib/libmarl_core.so            the framework core and every built-in scenario (torch-free)
#   lib/libmarl.so                 every built-in algorithm (links libmarl_core.so)
#   include/marl/...               the headers, by their path from the source root
#   lib/cmake/marl/                the package: find_package(marl) gives marl::marl and marl::core
#   share/marl/configs/            the presets
# marl::marl carries the include path, the third-party targets and their compile flags (for
# example toml++'s TOML_HEADER_ONLY=0 TOML_SHARED_LIB=1); libtorch stays private to libmarl.so,
# so a plugin that uses torch itself adds find_package(Torch).
include(CMakePackageConfigHelpers)

set(MARL_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/marl)

set_target_properties(marl PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
set_target_properties(marl_core PROPERTIES EXPORT_NAME core INSTALL_RPATH "$ORIGIN" INSTALL_RPATH_USE_LINK_PATH TRUE)
# The installed binary finds the installed libmarl.so beside it; both also keep the folders of
# the libraries they link outside the system paths (a libtorch inside a pip wheel).
set_target_properties(marl_cli PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}" INSTALL_RPATH_USE_LINK_PATH TRUE)
set_target_properties(marl PROPERTIES INSTALL_RPATH "$ORIGIN" INSTALL_RPATH_USE_LINK_PATH TRUE)

install(TARGETS marl_core marl marl_deps marl_cli EXPORT marlTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/marl)
foreach(folder framework algorithms scenarios)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${folder} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/marl
    FILES_MATCHING PATTERN "*.h")
endforeach()
install(DIRECTORY ${PROJECT_SOURCE_DIR}/configs DESTINATION ${CMAKE_INSTALL_DATADIR}/marl)
install(EXPORT marlTargets NAMESPACE marl:: DESTINATION ${MARL_INSTALL_CMAKEDIR})

# The plugin API version, read from the header that defines it, so a plugin's build can check it.
file(STRINGS ${PROJECT_SOURCE_DIR}/framework/core/plugin.h api_line REGEX "kPluginApiVersion = [0-9]+;")
string(REGEX MATCH "[0-9]+" MARL_PLUGIN_API_VERSION "${api_line}")
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/marlConfig.cmake.in
  ${PROJECT_BINARY_DIR}/marlConfig.cmake INSTALL_DESTINATION ${MARL_INSTALL_CMAKEDIR}
  PATH_VARS CMAKE_INSTALL_BINDIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/marlConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/marlConfig.cmake ${PROJECT_BINARY_DIR}/marlConfigVersion.cmake
  DESTINATION ${MARL_INSTALL_CMAKEDIR})
