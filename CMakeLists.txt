cmake_minimum_required(VERSION 3.25)
project(marl LANGUAGES CXX VERSION 0.1.0)

# marl: a multi-agent reinforcement learning framework.
#
# Every component (framework core, each scenario, each algorithm) is an OBJECT library, linked
# into one of two shared libraries: libmarl_core.so (the framework core and the scenarios,
# torch-free) and libmarl.so (the learners, on libtorch), which links libmarl_core.so. The
# `marl` binary, the tests, the benchmarks and plugins with algorithms link libmarl.so; the
# Python bindings (python/) and scenario plugins need only libmarl_core.so. Because the objects
# live in shared libraries, the static registrars of built-in scenarios and algorithms always run.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MARL_BUILD_LEARNERS "Build the learners (libmarl.so, libtorch) and the marl binary; OFF builds libmarl_core.so alone" ON)
option(MARL_BUILD_PYTHON "Build the Python extension (python/, pybind11): pip install . sets it" OFF)
option(MARL_BUILD_TESTS "Build the GoogleTest suites" ON)
option(MARL_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
set(MARL_EXCLUDE "" CACHE STRING "Component folders to leave out (development only)")
option(MARL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MARL_SANITIZE_TORCH "With MARL_SANITIZE, also instrument the files that include libtorch (slow to compile)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(MARL_SANITIZE)
  # Every undefined-behaviour report is fatal; -g1 (line tables only) lets reports name file:line.
  # libtorch and the other Debian libraries are not instrumented: scripts/sanitize.sh sets the
  # runtime options and the third-party suppressions (tests/sanitizer/) this needs.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined -g1)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(MarlHelpers)

# Debian's libtorch-dev (1.13, CPU) by default; another libtorch (PyPI's torch 2.x wheel, a CUDA
# build) through CMAKE_PREFIX_PATH: scripts/build_torch2.sh.
if(MARL_BUILD_LEARNERS)
find_package(Torch REQUIRED)
message(STATUS "marl: libtorch ${Torch_VERSION} (${Torch_DIR})")
# Every torch library must come from that libtorch: TorchConfig.cmake searches the system paths
# first, so with Debian's libtorch-dev installed a wheel's build could mix two libtorch versions.
get_filename_component(torch_prefix "${TORCH_INSTALL_PREFIX}" REALPATH)
foreach(library ${TORCH_LIBRARIES})
  get_filename_component(library_path "${library}" REALPATH)
  if(library MATCHES "^/" AND TORCH_INSTALL_PREFIX AND NOT library_path MATCHES "^${torch_prefix}/"
     AND library MATCHES "/lib(torch|torch_cpu|torch_cuda|c10|c10_cuda)\\.so")
    message(FATAL_ERROR "marl: ${library} is not part of the libtorch in ${TORCH_INSTALL_PREFIX}; set its "
                        "<name>_LIBRARY cache variable to the one there (scripts/build_torch2.sh does)")
  endif()
endforeach()
else()
  message(STATUS "marl: MARL_BUILD_LEARNERS=OFF: libmarl_core.so alone (the framework core and the scenarios)")
  set(MARL_BUILD_TESTS OFF)
  set(MARL_BUILD_BENCHMARKS OFF)
endif()
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED COMPONENTS filesystem)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)  # crc32 of the checkpoints (framework/core/io.cc)
marl_check_blas()
marl_define_dependency_targets()

# The two libraries. Headers are included by their path from the source root
# ("framework/core/plugin.h"), in the build tree and in an installed prefix alike.
add_library(marl_core SHARED)
add_library(marl::core ALIAS marl_core)
target_include_directories(marl_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
                                            $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/marl>)
target_link_libraries(marl_core PUBLIC marl_deps)
# Every symbol the core uses is its own or a dependency's: nothing of libmarl.so (libtorch).
target_link_options(marl_core PRIVATE "LINKER:--no-undefined")
set_target_properties(marl_core PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
if(MARL_BUILD_LEARNERS)
  add_library(marl SHARED)
  add_library(marl::marl ALIAS marl)
  target_link_libraries(marl PUBLIC marl_core)
  # A program that links libmarl.so for its registrars alone (the marl binary calls only the
  # core's cli::main) must keep it: the toolchain's --as-needed would drop it otherwise.
  target_link_options(marl INTERFACE "LINKER:--no-as-needed")
endif()

add_subdirectory(framework)
add_subdirectory(scenarios)
if(MARL_BUILD_LEARNERS)
  add_subdirectory(algorithms)

  add_executable(marl_cli framework/cli/main.cc)
  set_target_properties(marl_cli PROPERTIES OUTPUT_NAME marl RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  target_link_libraries(marl_cli PRIVATE marl)

  add_subdirectory(plugins)

  # The SDK: `cmake --install build --prefix PREFIX` installs the headers, libmarl_core.so,
  # libmarl.so, the marl binary, the presets and marlConfig.cmake, so that an out-of-tree
  # plugin writes find_package(marl) and links marl::marl, or marl::core for a scenario alone
  # (docs/extending.md; tests/sdk/ builds one).
  include(MarlInstall)
endif()
if(MARL_BUILD_PYTHON)
  add_subdirectory(python)
endif()

if(MARL_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(MARL_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()
