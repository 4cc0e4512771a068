// Channel cost of one uavbs step: path loss for every UAV-user pair, the SNR matrix [M x N]
// (path loss, received power and SNR), and the SINR of a joint association of M links (eq. 17).
// M = 4 UAVs, N in {20, 40, 160, 640} users. The environment's target is a full step under
// 2 us at M = 4, N = 40.

#include <benchmark/benchmark.h>

#include <array>
#include <vector>

#include "framework/core/rng.h"
#include "scenarios/uavbs/geometry.h"
#include "scenarios/uavbs/path_loss.h"
#include "scenarios/uavbs/sinr.h"

namespace marl::uavbs {
namespace {

constexpr int kUavCount = 4;

struct Scene {
  Building building;
  ChannelParams params;
  FloorAwareOutdoorIndoorLoss model{Building{}, ChannelParams{}};
  std::vector<Vec3> users;
  UserColumns columns;
  // Several UAV configurations on the grid, cycled through so that no result is reused.
  std::vector<std::array<Vec3, kUavCount>> uav_sets;

  explicit Scene(std::size_t user_count) {
    Rng rng(2024);
    UserLayoutParams user_params;
    user_params.count = static_cast<int>(user_count);
    users = sample_user_positions(building, user_params, rng);
    columns.assign(building, users);
    const std::vector<OperationalRegion> regions =
        operational_regions(building, RegionParams{}, kUavCount);
    for (int set = 0; set < 16; ++set) {
      std::array<Vec3, kUavCount> uavs;
      for (int m = 0; m < kUavCount; ++m) {
        uavs[static_cast<std::size_t>(m)] =
            sample_start_position(building, regions[static_cast<std::size_t>(m)], 10.0, rng);
      }
      uav_sets.push_back(uavs);
    }
  }
};

void BM_PathLossRow(benchmark::State& state) {
  const Scene scene(static_cast<std::size_t>(state.range(0)));
  std::vector<double> row(scene.users.size());
  std::size_t set = 0;
  for (auto _ : state) {
    scene.model.path_loss_row_db(scene.uav_sets[set][0], scene.columns, row);
    benchmark::DoNotOptimize(row.data());
    benchmark::ClobberMemory();
    set = (set + 1) % scene.uav_sets.size();
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}

void BM_PathLossAllPairs(benchmark::State& state) {
  const Scene scene(static_cast<std::size_t>(state.range(0)));
  const std::size_t n = scene.users.size();
  std::vector<double> loss(kUavCount * n);
  std::size_t set = 0;
  for (auto _ : state) {
    for (std::size_t m = 0; m < kUavCount; ++m) {
      scene.model.path_loss_row_db(scene.uav_sets[set][m], scene.columns,
                                   std::span(loss).subspan(m * n, n));
    }
    benchmark::DoNotOptimize(loss.data());
    benchmark::ClobberMemory();
    set = (set + 1) % scene.uav_sets.size();
  }
  state.SetItemsProcessed(state.iterations() * kUavCount * state.range(0));
}

// The per-pair reference path (components), for comparison with the kernel.
void BM_PathLossAllPairsScalarReference(benchmark::State& state) {
  const Scene scene(static_cast<std::size_t>(state.range(0)));
  const std::size_t n = scene.users.size();
  std::vector<double> loss(kUavCount * n);
  std::size_t set = 0;
  for (auto _ : state) {
    for (std::size_t m = 0; m < kUavCount; ++m) {
      for (std::size_t user = 0; user < n; ++user) {
        loss[m * n + user] =
            scene.model.components(scene.users[user], scene.uav_sets[set][m]).pl_db;
      }
    }
    benchmark::DoNotOptimize(loss.data());
    benchmark::ClobberMemory();
    set = (set + 1) % scene.uav_sets.size();
  }
  state.SetItemsProcessed(state.iterations() * kUavCount * state.range(0));
}

void BM_SnrMatrix(benchmark::State& state) {
  const Scene scene(static_cast<std::size_t>(state.range(0)));
  const std::size_t n = scene.users.size();
  std::vector<double> loss(kUavCount * n), power(kUavCount * n), snr_db(kUavCount * n),
      snr_linear(kUavCount * n);
  std::size_t set = 0;
  for (auto _ : state) {
    for (std::size_t m = 0; m < kUavCount; ++m) {
      const ChannelRow row{std::span(loss).subspan(m * n, n), std::span(power).subspan(m * n, n),
                           std::span(snr_db).subspan(m * n, n),
                           std::span(snr_linear).subspan(m * n, n)};
      compute_channel_row(scene.model, scene.params, scene.uav_sets[set][m], scene.columns, row);
    }
    benchmark::DoNotOptimize(power.data());
    benchmark::DoNotOptimize(snr_db.data());
    benchmark::ClobberMemory();
    set = (set + 1) % scene.uav_sets.size();
  }
  state.SetItemsProcessed(state.iterations() * kUavCount * state.range(0));
}

void BM_JointAssociationSinr(benchmark::State& state) {
  const Scene scene(static_cast<std::size_t>(state.range(0)));
  const std::size_t n = scene.users.size();
  std::vector<double> loss(kUavCount * n), power(kUavCount * n);
  for (std::size_t m = 0; m < kUavCount; ++m) {
    const ChannelRow row{
        std::span(loss).subspan(m * n, n), std::span(power).subspan(m * n, n), {}, {}};
    compute_channel_row(scene.model, scene.params, scene.uav_sets[0][m], scene.columns, row);
  }
  const ReceivedPowerView view(power, kUavCount, n);
  const double noise_mw = dbm_to_mw(scene.params.noise_dbm);
  // Joint requests of M distinct users, cycled.
  Rng rng(5);
  std::vector<std::array<Link, kUavCount>> requests(64);
  for (auto& request : requests) {
    for (int m = 0; m < kUavCount; ++m) {
      int user;
      bool taken;
      do {
        user = static_cast<int>(rng.uniform_int(n));
        taken = false;
        for (int k = 0; k < m; ++k) taken |= request[static_cast<std::size_t>(k)].user == user;
      } while (taken);
      request[static_cast<std::size_t>(m)] = {m, user};
    }
  }
  std::array<double, kUavCount> sinr{};
  std::size_t next = 0;
  for (auto _ : state) {
    link_sinr_linear(view, requests[next], noise_mw, sinr);
    benchmark::DoNotOptimize(sinr.data());
    benchmark::ClobberMemory();
    next = (next + 1) % requests.size();
  }
  state.SetItemsProcessed(state.iterations() * kUavCount);
}

#define MARL_USER_COUNTS ->Arg(20)->Arg(40)->Arg(160)->Arg(640)
BENCHMARK(BM_PathLossRow) MARL_USER_COUNTS;
BENCHMARK(BM_PathLossAllPairs) MARL_USER_COUNTS;
BENCHMARK(BM_PathLossAllPairsScalarReference) MARL_USER_COUNTS;
BENCHMARK(BM_SnrMatrix) MARL_USER_COUNTS;
BENCHMARK(BM_JointAssociationSinr) MARL_USER_COUNTS;
#undef MARL_USER_COUNTS

}  // namespace
}  // namespace marl::uavbs
