# GoogleTest suites, one executable per area; every TEST is its own ctest entry.
marl_add_all_subdirectories()
