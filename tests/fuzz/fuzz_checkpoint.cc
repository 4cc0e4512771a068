// Fuzz target: the payload of a checkpoint (framework/train/trainer.cc read_checkpoint: the
// trainer's section, then the learner's), framed by write_archive_file with a correct header
// and CRC-32 so that every input reaches the payload parser.
//
// Input: the payload (a real checkpoint's bytes after its 24-byte header). A checkpoint that
// loads must hold the episode count its file name says.

#include <span>

#include "framework/core/archive.h"
#include "tests/fuzz/fuzz_checkpoint_support.h"
#include "tests/fuzz/fuzz_support.h"

using namespace marl;

namespace {
const fuzz::CheckpointReader* reader = nullptr;
}

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  static const fuzz::CheckpointReader instance;
  reader = &instance;
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  write_archive_file(reader->file, std::span<const std::uint8_t>(data, size));
  reader->read_and_check();
  return 0;
}
