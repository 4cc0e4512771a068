# Plugins shipped as examples; each folder builds one shared library into build/plugins/.
add_subdirectory(example_corridor)
