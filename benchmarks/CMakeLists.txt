# Google Benchmark programs, one folder per area.
marl_add_all_subdirectories()
