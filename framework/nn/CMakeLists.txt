# Batched networks and torch helpers. nn.cc and entity_network.cc (the entity network and
# AgentNetwork) are the component's torch translation units (torch headers dominate compile
# time); the public headers threads.h, mlp_shape.h and network_kind.h do not include torch,
# torch_modules.h, entity_network.h and agent_network.h do and are for torch-using code only.
marl_add_component(marl_nn TORCH SOURCES
  nn.cc
  entity_network.cc)

# The torch-free batched MLP (native_mlp.h) calls the BLAS's sgemm directly: the libblas.so.3
# that libtorch loads too (OpenBLAS with libopenblas0-openmp; marl_check_blas warns about the
# reference one). The versioned name is enough to link, so no -dev package is needed.
find_library(MARL_BLAS_LIBRARY NAMES blas libblas.so.3 REQUIRED)
message(STATUS "marl: native MLP kernels link ${MARL_BLAS_LIBRARY}")
marl_add_component(marl_nn_native SOURCES
  native_mlp.cc
  DEPENDS ${MARL_BLAS_LIBRARY})
# Members of a batched pass run in parallel through OpenMP (libgomp, the runtime libtorch uses,
# so torch's thread count, trainer.threads, applies to both).
find_package(OpenMP REQUIRED COMPONENTS CXX)
target_link_libraries(marl_nn_native PUBLIC OpenMP::OpenMP_CXX)
# std::sqrt may set errno, which keeps GCC from vectorising the Adam loop (4x slower); nothing
# here reads errno.
target_compile_options(marl_nn_native PRIVATE -fno-math-errno)
