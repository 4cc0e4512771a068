# Replay storage and samplers (pure C++, no torch).
marl_add_component(marl_replay SOURCES
  replay_storage.cc
  segment_tree.cc
  samplers.cc)
