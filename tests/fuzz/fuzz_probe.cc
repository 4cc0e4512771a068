// Fuzz target: the `marl probe uavbs` JSON Lines reader (scenarios/uavbs/uavbs_inputs.cc,
// Prober::answer_line) with the default uavbs scenario (users inside a 40 x 40 x 50 m
// building, UAVs outside it).
//
// Input: JSON Lines, one query per line. Every line gets one answer, which must be one line of
// valid JSON: the figures, or {"error": ..., "line": N}.

#include <nlohmann/json.hpp>

#include "framework/config/params.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/uavbs_inputs.h"
#include "tests/fuzz/fuzz_support.h"

using namespace marl;

namespace {
const uavbs::Prober* prober = nullptr;
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  static const config::Params params = validate_scenario_table(registries().scenarios.get("uavbs"), {});
  static const uavbs::Prober instance(uavbs::UavbsConfig::from_params(params));
  prober = &instance;
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  int number = 0;
  for (const std::string& line : fuzz::split_lines(fuzz::as_text(data, size))) {
    ++number;
    const uavbs::Prober::Answer answer = prober->answer_line(line, number);
    fuzz::check(answer.json.find('\n') == std::string::npos, "an answer spans several lines: " + answer.json);
    fuzz::check(nlohmann::json::accept(answer.json), "an answer is not valid JSON: " + answer.json);
    const auto parsed = nlohmann::json::parse(answer.json);
    fuzz::check(parsed.is_object() && parsed.contains("error") == answer.error,
                "an answer's error flag disagrees with its text: " + answer.json);
  }
  return 0;
}
