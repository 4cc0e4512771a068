# One folder per algorithm family: its code, its registration, its README.
add_subdirectory(random)
add_subdirectory(dqn)
