#include "tests/fuzz/fuzz_checkpoint_support.h"

#include "framework/train/experiment.h"
#include "framework/train/trainer.h"
#include "tests/fuzz/fuzz_support.h"

namespace marl::fuzz {

CheckpointReader::CheckpointReader() {
  const Experiment experiment = load_experiment(MARL_SOURCE_DIR "/configs/matrix_game/climbing.toml", {});
  env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  learner = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, LearnerContext{});
  run_dir = scratch_dir() / "run";
  file = run_dir / "checkpoints" / "episode_000000004.ckpt";
}

void CheckpointReader::read_and_check() const {
  std::int64_t episodes = -1;
  if (!accepted([&] { episodes = load_latest_checkpoint(run_dir, *learner); })) return;
  check(episodes == 4, "a checkpoint named episode_000000004.ckpt loaded as " + std::to_string(episodes) + " episodes");
}

}  // namespace marl::fuzz
