# bench_batched_mlp.cc includes torch itself, so it links marl_torch.
marl_add_benchmark(marl_nn_bench SOURCES bench_batched_mlp.cc LINK marl_torch)
# bench_gemm.cc measures the candidates for the native MLP's products (BLIS loaded at run time).
marl_add_benchmark(marl_gemm_bench SOURCES bench_gemm.cc LINK ${CMAKE_DL_LIBS})
