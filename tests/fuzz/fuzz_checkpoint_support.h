#pragma once
// What the checkpoint targets (fuzz_archive, fuzz_checkpoint) share: a run folder whose one
// checkpoint file the input becomes, read by the trainer's checkpoint reader
// (framework/train/trainer.cc load_latest_checkpoint) into a torch-free learner.

#include <filesystem>
#include <memory>
#include <string_view>

#include "framework/core/env.h"
#include "framework/core/learner.h"

namespace marl::fuzz {

struct CheckpointReader {
  std::unique_ptr<MultiAgentEnv> env;
  std::unique_ptr<Learner> learner;
  std::filesystem::path run_dir;
  std::filesystem::path file;  // <run_dir>/checkpoints/episode_000000004.ckpt

  // The climbing matrix game with the random learner (configs/matrix_game/climbing.toml).
  CheckpointReader();
  // Reads `file`; a checkpoint it accepts must say it holds the 4 episodes its name says.
  void read_and_check() const;
};

}  // namespace marl::fuzz
