// Fuzz target: a checkpoint file as it lies on disk (framework/core/io.cc read_archive_file:
// magic, format version, payload size, CRC-32), then the trainer's reader of its payload.
//
// Input: the whole file. Nearly every mutation breaks the CRC and is refused there;
// fuzz_checkpoint fixes the CRC up to reach the payload parser.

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
  fuzz::write_file(reader->file, fuzz::as_text(data, size));
  reader->read_and_check();
  return 0;
}
