# One folder per scenario: its code, its registration, its README.
marl_add_all_subdirectories()
