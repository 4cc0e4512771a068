marl_add_benchmark(marl_ppo_bench SOURCES bench_ppo.cc LINK marl_torch)
