#pragma once
// One table of a parsed run config, for code that reads part of a config without resolving the
// whole experiment: `marl check-env --config` and the Python bindings (which load no algorithm).
// experiment_from_tree reads its tables through the same functions.

#include <string>

#include "framework/config/value.h"

namespace marl {

// tree[key] as a table: an empty one when the key is absent, an error naming where it was set
// when it is not a table.
const config::Table& config_table(const config::Table& tree, const std::string& key);

// The [scenario] table of a parsed run config (`source` names it in messages). When `scenario`
// is not empty, a config whose [scenario] name differs is refused, naming both.
config::Table scenario_table_of(const config::Table& tree, const std::string& source, const std::string& scenario);

}  // namespace marl
