# bench_batched_mlp.cc includes torch itself, so it links marl_torch.
marl_add_benchmark(marl_nn_bench SOURCES bench_batched_mlp.cc LINK marl_torch)
