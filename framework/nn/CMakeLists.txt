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
# The versioned name first: libblas.so may be another BLAS's development link (BLIS's, say).
find_library(MARL_BLAS_LIBRARY NAMES libblas.so.3 blas REQUIRED)
message(STATUS "marl: native MLP kernels link ${MARL_BLAS_LIBRARY}")
marl_add_component(marl_nn_native SOURCES
  native_mlp.cc
  DEPENDS ${MARL_BLAS_LIBRARY})
# libxsmm (Debian's libxsmm-dev, a static library) generates the native MLP's matrix products
# for their exact shapes (native_mlp.h, GemmLibrary). Optional: without it the BLAS computes
# them and network.native_gemm = "libxsmm" is refused. Its symbols stay inside libmarl.so.
option(MARL_WITH_LIBXSMM "use libxsmm for the native MLP's matrix products where it is installed" ON)
set(marl_have_libxsmm 0)
if(MARL_WITH_LIBXSMM)
  find_path(MARL_LIBXSMM_INCLUDE_DIR libxsmm.h)
  find_library(MARL_LIBXSMM_LIBRARY NAMES libxsmm.a xsmm)
  if(MARL_LIBXSMM_INCLUDE_DIR AND MARL_LIBXSMM_LIBRARY)
    set(marl_have_libxsmm 1)
    message(STATUS "marl: native MLP products by libxsmm (${MARL_LIBXSMM_LIBRARY})")
    target_include_directories(marl_nn_native PRIVATE ${MARL_LIBXSMM_INCLUDE_DIR})
    # libxsmm's fallback calls the BLAS (sgemm_): it links after libxsmm.
    target_link_libraries(marl_nn_native PUBLIC ${MARL_LIBXSMM_LIBRARY} ${MARL_BLAS_LIBRARY} ${CMAKE_DL_LIBS})
    target_link_options(marl PRIVATE "LINKER:--exclude-libs,libxsmm.a")
  else()
    message(STATUS "marl: libxsmm not found (apt-get install libxsmm-dev): native MLP products by the BLAS")
  endif()
endif()
target_compile_definitions(marl_nn_native PRIVATE MARL_HAVE_LIBXSMM=${marl_have_libxsmm})
# Members of a batched pass run in parallel through OpenMP (libgomp, the runtime libtorch uses,
# so torch's thread count, trainer.threads, applies to both).
find_package(OpenMP REQUIRED COMPONENTS CXX)
target_link_libraries(marl_nn_native PUBLIC OpenMP::OpenMP_CXX)
# std::sqrt may set errno, which keeps GCC from vectorising the Adam loop (4x slower); nothing
# here reads errno.
target_compile_options(marl_nn_native PRIVATE -fno-math-errno)
