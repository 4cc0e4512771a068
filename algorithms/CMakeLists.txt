# One folder per algorithm family: its code, its registration, its README.
marl_add_all_subdirectories()
