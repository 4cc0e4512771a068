marl_add_component(marl_framework_core SOURCES
  core/env.cc core/io.cc core/registry.cc core/plugin.cc
  config/value.cc config/params.cc config/loader.cc
  io/tensorboard.cc
  train/experiment.cc train/table_file.cc train/progress.cc train/trainer.cc train/statistics.cc train/sweep.cc train/results_store.cc train/report.cc train/marl_eval_export.cc
  cli/commands.cc cli/check_env.cc)
add_subdirectory(replay)
add_subdirectory(nn)
