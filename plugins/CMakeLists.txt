# Plugins shipped as examples; each folder builds one shared library into build/plugins/.
marl_add_all_subdirectories()
