#pragma once
// The `marl` command line. Built-in commands live in framework/cli; a scenario or algorithm can
// add its own (`marl probe uavbs`) by registering a CommandInfo, as components register
// themselves.

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace marl::cli {

struct CommandInfo {
  std::string name;
  std::string help;
  // Declares the command's options on `command` and returns the function that runs it (after
  // parsing), which returns the process exit code.
  std::function<std::function<int()>(CLI::App& command)> setup;
};

std::vector<CommandInfo>& commands();

struct CommandRegistrar {
  explicit CommandRegistrar(CommandInfo info) { commands().push_back(std::move(info)); }
};

// Runs the command line; prints errors as "marl: error: ..." and returns the exit code.
int main(int argc, char** argv);

// Scenario-relative overrides: accepts "users.count=3" and "scenario.users.count=3".
std::vector<std::string> scenario_overrides(const std::vector<std::string>& sets);

// `marl export`'s probe check: whether the learner's greedy action, whose exported output is
// `chosen`, agrees with the exported network's argmax, whose output is `top`. The learner computes
// in float (libtorch, or the native kernels), the exported reference in double, so an action at
// most 1e-4 * (1 + |top|) below the top (a near-tie) agrees.
bool exported_action_agrees(float chosen, float top);

}  // namespace marl::cli
