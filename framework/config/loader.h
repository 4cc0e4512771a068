#pragma once
// Loading a config file into one tree: `extends` composition and `--set` overrides.
//
//   extends = "base.toml"            # or ["a.toml", "b.toml"]: later files win
//   --set scenario.users.count=24    # the value is read as TOML: [1,2], "x", true, 3.5
//   --set algo.name=dqn              # a bare word is taken as a string

#include <string>
#include <vector>

#include "framework/config/value.h"

namespace marl::config {

// Parses `path`, resolving `extends` (relative to the including file, cycles are errors)
// and removing the `extends` key from the result.
Table load_config_file(const std::string& path);

// Applies one "key=value" override to the tree; errors name the option.
void apply_override(Table& tree, const std::string& assignment);
void apply_overrides(Table& tree, const std::vector<std::string>& assignments);

// Parses the value part of an override as TOML, falling back to a bare string.
Value parse_override_value(const std::string& text, const std::string& assignment);

}  // namespace marl::config
