// Fuzz target: the uavbs layout CSV (scenarios/uavbs/layout_file.cc read_layout_file) and the
// checks UavbsConfig::from_params makes on the users it reads (users.layout_file).
//
// Input: the CSV file. An accepted file gives at least one user, every coordinate finite; an
// accepted config puts every user strictly inside the building, as many as the file's rows.

#include <cmath>

#include "framework/config/loader.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/layout_file.h"
#include "scenarios/uavbs/uavbs_params.h"
#include "tests/fuzz/fuzz_support.h"

using namespace marl;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto path = fuzz::scratch_dir() / "layout.csv";
  fuzz::write_file(path, fuzz::as_text(data, size));
  std::vector<uavbs::Vec3> users;
  if (!fuzz::accepted([&] { users = uavbs::read_layout_file(path.string()); })) return 0;
  fuzz::check(!users.empty(), "an accepted layout has no users");
  for (const auto& user : users)
    fuzz::check(std::isfinite(user.x()) && std::isfinite(user.y()) && std::isfinite(user.z()),
                "an accepted layout has a non-finite coordinate");

  config::Table table;
  config::apply_override(table, "users.layout_file=\"" + path.string() + "\"");
  uavbs::UavbsConfig config;
  if (!fuzz::accepted([&] {
        config = uavbs::UavbsConfig::from_params(validate_scenario_table(registries().scenarios.get("uavbs"), table));
      }))
    return 0;
  fuzz::check(config.file_users_m.size() == users.size() && config.users.count == static_cast<int>(users.size()),
              "the config's users differ from the file's rows");
  for (const auto& user : config.file_users_m)
    fuzz::check(uavbs::strictly_inside(config.building, user), "an accepted user is not inside the building");
  return 0;
}
