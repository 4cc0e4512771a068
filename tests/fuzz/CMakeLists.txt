cmake_minimum_required(VERSION 3.25)
# The libFuzzer targets: a project of its own, built with clang by scripts/fuzz.sh
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++
# The main build's marl_add_all_subdirectories() also finds this file; there it adds nothing.
if(NOT CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  return()
endif()
project(marl_fuzz LANGUAGES CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

get_filename_component(MARL_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(ZLIB REQUIRED)

# Every sanitizer finding aborts, so that libFuzzer records it as a crash.
set(MARL_FUZZ_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

# Only the torch-free sources the parsers need, instrumented for coverage. TOML++ is Debian's
# shared library, as in the main build: compiled from its headers with UBSan, TOML++ 3.3.0
# reports undefined behaviour of its own on some inputs (tests/fuzz/README.md), which would
# stop every run at the first such input.
add_library(marl_fuzz_sources OBJECT
  ${MARL_ROOT}/framework/config/value.cc
  ${MARL_ROOT}/framework/config/params.cc
  ${MARL_ROOT}/framework/config/loader.cc
  ${MARL_ROOT}/framework/core/compute_threads.cc
  ${MARL_ROOT}/framework/core/env.cc
  ${MARL_ROOT}/framework/core/folder_lock.cc
  ${MARL_ROOT}/framework/core/io.cc
  ${MARL_ROOT}/framework/core/registry.cc
  ${MARL_ROOT}/framework/core/stop_signal.cc
  ${MARL_ROOT}/framework/io/tensorboard.cc
  ${MARL_ROOT}/framework/replay/samplers.cc
  ${MARL_ROOT}/framework/replay/segment_tree.cc
  ${MARL_ROOT}/framework/train/episode.cc
  ${MARL_ROOT}/framework/train/evaluation_log.cc
  ${MARL_ROOT}/framework/train/evaluation_summary.cc
  ${MARL_ROOT}/framework/train/experiment.cc
  ${MARL_ROOT}/framework/train/inference_timing.cc
  ${MARL_ROOT}/framework/train/progress.cc
  ${MARL_ROOT}/framework/train/run_folder.cc
  ${MARL_ROOT}/framework/train/statistics.cc
  ${MARL_ROOT}/framework/train/table_file.cc
  ${MARL_ROOT}/framework/train/trainer.cc
  ${MARL_ROOT}/scenarios/uavbs/geometry.cc
  ${MARL_ROOT}/scenarios/uavbs/path_loss.cc
  ${MARL_ROOT}/scenarios/uavbs/sinr.cc
  ${MARL_ROOT}/scenarios/uavbs/mcs.cc
  ${MARL_ROOT}/scenarios/uavbs/energy.cc
  ${MARL_ROOT}/scenarios/uavbs/uavbs_env.cc
  ${MARL_ROOT}/scenarios/uavbs/uavbs_params.cc
  ${MARL_ROOT}/scenarios/uavbs/layout_file.cc
  ${MARL_ROOT}/scenarios/uavbs/uavbs_inputs.cc
  ${MARL_ROOT}/scenarios/uavbs/trace.cc
  ${MARL_ROOT}/scenarios/matrix_game/matrix_game.cc
  ${MARL_ROOT}/algorithms/random/random_learner.cc
  ${MARL_ROOT}/algorithms/dqn/dqn_config.cc
  fuzz_support.cc
  fuzz_registry.cc
  fuzz_checkpoint_support.cc)
target_include_directories(marl_fuzz_sources PUBLIC ${MARL_ROOT})
target_compile_definitions(marl_fuzz_sources PUBLIC MARL_SOURCE_DIR="${MARL_ROOT}")
target_compile_options(marl_fuzz_sources PUBLIC ${MARL_FUZZ_FLAGS} -fsanitize=fuzzer-no-link)
target_link_libraries(marl_fuzz_sources PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt
  tomlplusplus::tomlplusplus Threads::Threads ZLIB::ZLIB)
# The same options as the main build's uavbs physics (scenarios/uavbs/CMakeLists.txt).
set_source_files_properties(${MARL_ROOT}/scenarios/uavbs/geometry.cc ${MARL_ROOT}/scenarios/uavbs/path_loss.cc
  PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-ffp-contract=off")

# One executable per parser; `scripts/fuzz.sh` runs each over tests/fuzz/corpus/<target>/.
set(MARL_FUZZ_TARGETS fuzz_config fuzz_set fuzz_probe fuzz_rollout fuzz_layout fuzz_archive fuzz_checkpoint)
foreach(target ${MARL_FUZZ_TARGETS})
  add_executable(${target} ${target}.cc)
  target_link_libraries(${target} PRIVATE marl_fuzz_sources)
  target_link_options(${target} PRIVATE ${MARL_FUZZ_FLAGS} -fsanitize=fuzzer)
endforeach()
