# The Python extension marlcpp._core (pybind11), built by `pip install .` (pyproject.toml at the
# repository root configures the project with MARL_BUILD_LEARNERS=OFF and MARL_BUILD_PYTHON=ON).
# It links libmarl_core.so alone: the framework core and the scenarios, no libtorch, so that a
# user's own torch never meets marl's in one Python process. The wheel holds the package
# python/marlcpp, the extension and libmarl_core.so beside it (found through $ORIGIN).
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

pybind11_add_module(marlcpp_core MODULE src/bindings.cc)
set_target_properties(marlcpp_core PROPERTIES OUTPUT_NAME _core INSTALL_RPATH "$ORIGIN")
target_link_libraries(marlcpp_core PRIVATE marl_core)

if(SKBUILD)
  install(TARGETS marlcpp_core LIBRARY DESTINATION marlcpp)
  install(TARGETS marl_core LIBRARY DESTINATION marlcpp NAMELINK_SKIP)
endif()
