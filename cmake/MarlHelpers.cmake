# Helpers shared by every folder's CMakeLists.txt.

# Interface targets: marl_deps carries the third-party dependencies every component may use;
# libtorch is not on it, only the components that need torch link marl_torch.
function(marl_define_dependency_targets)
  add_library(marl_deps INTERFACE)
  target_link_libraries(marl_deps INTERFACE Eigen3::Eigen Boost::boost Boost::filesystem
    tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json CLI11::CLI11 fmt::fmt SQLite::SQLite3 Threads::Threads ${CMAKE_DL_LIBS})
  add_library(marl_torch INTERFACE)
  if(NOT MARL_BUILD_LEARNERS)
    return()
  endif()
  target_link_libraries(marl_torch INTERFACE ${TORCH_LIBRARIES})
  # PyPI's libtorch 2.x ships fmt's headers (a newer fmt than Debian's libfmt) in its include
  # folder, which the files that include torch search before /usr/include: those files use that
  # fmt header-only, so that nothing refers to a symbol of a libfmt of another version.
  foreach(dir ${TORCH_INCLUDE_DIRS})
    if(EXISTS "${dir}/fmt/format.h" AND NOT dir IN_LIST CMAKE_CXX_IMPLICIT_INCLUDE_DIRECTORIES)
      target_compile_definitions(marl_torch INTERFACE FMT_HEADER_ONLY=1)
      break()
    endif()
  endforeach()
  # A libtorch inside a pip wheel finds the CUDA libraries of the nvidia-* wheels beside it
  # through its own RPATH at run time; the linker, which checks an executable's indirect
  # dependencies, needs their folders named (else it takes an older libnccl from ld.so.cache).
  if(TORCH_INSTALL_PREFIX)
    file(GLOB nvidia_library_dirs LIST_DIRECTORIES true "${TORCH_INSTALL_PREFIX}/../nvidia/*/lib")
    foreach(dir ${nvidia_library_dirs})
      target_link_options(marl_deps INTERFACE "LINKER:-rpath-link,${dir}")
    endforeach()
  endif()
endfunction()

# In a sanitizer build, translation units that include libtorch's headers are compiled without
# instrumentation unless MARL_SANITIZE_TORCH is on: instrumenting libtorch's inline code makes
# those few files take most of a cold build (tens of minutes on two cores), while libtorch itself
# is not instrumented anyway. Everything else in marl is instrumented, and calls from the torch
# components into it are checked.
function(marl_skip_sanitizers_for_torch target)
  if(MARL_SANITIZE AND NOT MARL_SANITIZE_TORCH)
    target_compile_options(${target} PRIVATE -fno-sanitize=all)
  endif()
endfunction()

# Every TORCH component reuses one precompiled <torch/torch.h> (target marl_torch_pch) rather than
# precompiling its own: each .gch is about 600 MB and a minute of one core, so one per component
# took 5 GB of disk per build folder (a CI run failed while writing them, most likely for lack of
# disk) and a quarter of a cold build. marl_torch_pch is compiled with what every TORCH component is compiled
# with (marl_deps, marl_torch, the sanitizer exemption), which is what REUSE_FROM requires.
function(marl_use_torch_precompiled_header target)
  if(NOT TARGET marl_torch_pch)
    add_library(marl_torch_pch OBJECT ${PROJECT_SOURCE_DIR}/cmake/torch_precompiled_header.cc)
    target_include_directories(marl_torch_pch PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(marl_torch_pch PRIVATE marl_deps marl_torch)
    target_precompile_headers(marl_torch_pch PRIVATE <torch/torch.h>)
    marl_skip_sanitizers_for_torch(marl_torch_pch)
  endif()
  target_precompile_headers(${target} REUSE_FROM marl_torch_pch)
endfunction()

# marl_add_component(NAME SOURCES ... [CORE] [TORCH] [DEPENDS other_components...])
# Compiles SOURCES into an OBJECT library and adds its objects to one of the two shared libraries:
#   CORE   libmarl_core.so: the framework core and the scenarios, torch-free, which the Python
#          bindings (python/) and scenario plugins load without libtorch;
#   other  libmarl.so: the learners (algorithms, framework/nn), linked to libmarl_core.so.
# A CORE component must not use a symbol of libmarl.so (libmarl_core.so is linked with
# --no-undefined, so the build says so). TORCH gives the component libtorch's headers and the
# shared precompiled torch header, so that the heavy include is paid once per build, not once per
# file. With MARL_BUILD_LEARNERS=OFF (the Python package's build) only CORE components are built.
function(marl_add_component name)
  cmake_parse_arguments(ARG "CORE;TORCH" "" "SOURCES;DEPENDS" ${ARGN})
  if(ARG_CORE AND ARG_TORCH)
    message(FATAL_ERROR "marl_add_component(${name}): a CORE component cannot use libtorch")
  endif()
  if(NOT ARG_CORE AND NOT MARL_BUILD_LEARNERS)
    return()
  endif()
  add_library(${name} OBJECT ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC marl_deps ${ARG_DEPENDS})
  if(ARG_TORCH)
    target_link_libraries(${name} PUBLIC marl_torch)
    marl_skip_sanitizers_for_torch(${name})
    marl_use_torch_precompiled_header(${name})
  endif()
  if(ARG_CORE)
    set(library marl_core)
  else()
    set(library marl)
  endif()
  target_sources(${library} PRIVATE $<TARGET_OBJECTS:${name}>)
  target_link_libraries(${library} PRIVATE ${name})
endfunction()

# marl_add_test(NAME SOURCES ... [LABELS unit|learning|mpi] [LINK ...])
# One GoogleTest executable; each TEST becomes its own ctest entry.
function(marl_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LABELS;LINK" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE marl GTest::gtest GTest::gmock GTest::gtest_main ${ARG_LINK})
  if("marl_torch" IN_LIST ARG_LINK)
    marl_skip_sanitizers_for_torch(${name})
  endif()
  set(labels unit)
  if(ARG_LABELS)
    set(labels ${ARG_LABELS})
  endif()
  # One label per test: it is the test's tier (unit, learning, mpi). gtest_discover_tests
  # flattens its PROPERTIES list, so a second label would be read as a property name and the
  # properties after it (ENVIRONMENT) would be lost without a word.
  list(LENGTH labels label_count)
  if(NOT label_count EQUAL 1)
    message(FATAL_ERROR "marl_add_test(${name}): LABELS takes exactly one of unit, learning, mpi; got '${labels}'")
  endif()
  # marl_unit_tests builds every test executable labelled "unit" (what scripts/sanitize.sh runs).
  if("unit" IN_LIST labels)
    if(NOT TARGET marl_unit_tests)
      add_custom_target(marl_unit_tests)
    endif()
    add_dependencies(marl_unit_tests ${name})
  endif()
  include(GoogleTest)
  # A GTEST_SKIP shows as "Skipped" in ctest rather than as a pass, and
  # scripts/check_test_results.py fails the README's test command on any skip.
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PROPERTIES LABELS "${labels}" ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE" SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]"
    DISCOVERY_TIMEOUT 60)
endfunction()

# marl_add_benchmark(NAME SOURCES ...)
function(marl_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LINK" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE marl benchmark::benchmark benchmark::benchmark_main ${ARG_LINK})
endfunction()

# Warn when the BLAS that libtorch will load is the slow reference implementation.
function(marl_check_blas)
  set(candidates /usr/lib/x86_64-linux-gnu/libblas.so.3 /usr/lib/aarch64-linux-gnu/libblas.so.3)
  foreach(candidate ${candidates})
    if(EXISTS ${candidate})
      file(REAL_PATH ${candidate} resolved)
      if(resolved MATCHES "openblas|blis|mkl")
        message(STATUS "marl: BLAS in use: ${resolved}")
      else()
        message(WARNING "marl: libblas.so.3 resolves to ${resolved}, the slow reference BLAS. "
                        "Install libopenblas0-openmp (apt-get install -y libopenblas0-openmp).")
      endif()
      return()
    endif()
  endforeach()
  message(WARNING "marl: could not find libblas.so.3 to check which BLAS libtorch uses")
endfunction()

# marl_add_all_subdirectories(): adds every direct subfolder that has a CMakeLists.txt, in
# alphabetical order, except those listed in MARL_EXCLUDE. A new scenario, algorithm, test or
# benchmark folder needs no edit of its parent's CMakeLists.txt.
function(marl_add_all_subdirectories)
  file(GLOB children RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*)
  list(SORT children)
  foreach(child ${children})
    if(IS_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/${child} AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${child}/CMakeLists.txt
       AND NOT child IN_LIST MARL_EXCLUDE)
      add_subdirectory(${child})
    endif()
  endforeach()
endfunction()
