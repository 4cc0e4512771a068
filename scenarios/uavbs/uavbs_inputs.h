#pragma once
// The readers of the uavbs commands' user input, apart from the commands (uavbs_commands.cc) so
// that tests and the fuzz targets (tests/fuzz/) call them directly: one `marl probe uavbs` query
// line (JSON Lines) and one line of a `marl rollout` actions file.

#include <memory>
#include <string>
#include <vector>

#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs {

// Answers `marl probe uavbs` queries with the channel and energy models of one scenario config:
//   {"user":[x,y,z],"uav":[x,y,z]}            path loss terms and SNR
//   {"links":[{"uav":[..],"user":[..]},...]}  SINR, MCS and rate of each link
//   {"speed_mps":v}                           hover and propulsion power
class Prober {
 public:
  explicit Prober(UavbsConfig config);
  ~Prober();

  struct Answer {
    std::string json;    // one line of JSON (no newline): the figures, or {"error": ..., "line": N}
    bool error = false;
  };
  // The answer to input line `number` (1-based, for messages). Malformed JSON and invalid
  // queries give an error answer, never an exception.
  Answer answer_line(const std::string& line, int number) const;

 private:
  UavbsConfig config_;
  std::unique_ptr<PathLossModel> model_;
};

// Reads one line of a `marl rollout` actions file: a JSON array of one action index per agent,
// each in [0, A) and legal under the environment's current masks. Throws marl::Error starting
// with `where` (for example "actions.jsonl:3: slot 2") otherwise.
std::vector<int> read_rollout_actions(const std::string& line, const std::string& where, const UavbsEnv& env);

}  // namespace marl::uavbs
