// The candidates for the native MLP's matrix products, on the exact products of one agent's
// Double DQN update (framework/nn/native_mlp.h): each product of the forward passes (the online
// network over [s; s'], the target over s'), and of the backward pass (dW = x^T g for every layer,
// dx = g W^T for every layer but the first), at the three sizes of docs/performance.md, and the
// 1024^3 product, one thread each; and the products of one agent's entity-network update
// (general_cpu.toml at N = 40 slots, batch 64: the parts of framework/nn/entity_network.h, those
// over every slot with 64 x 40 rows per pass), the shapes libtorch multiplies for it:
//   blas     the BLAS's sgemm (OpenBLAS, the library libtorch loads), nn::gemm(kBlas)
//   libxsmm  libxsmm's generated kernels, nn::gemm(kLibxsmm) (a build with libxsmm-dev)
//   blis     BLIS's bli_sgemm, loaded at run time from Debian's libblis4-openmp when it is
//            installed (not a dependency of marl: only measured). BLIS 0.9 does not know AMD's
//            Zen 5 and runs its generic kernels there unless BLIS_ARCH_TYPE names a family (skx,
//            zen3); benchmark_learner.sh --only gemm measures it both ways.
// Names: BM_Gemm/<library>/<size>/<product>/rows x cols x inner; the counter is GFLOP/s.

#include <benchmark/benchmark.h>
#include <dlfcn.h>

#include <cstdint>
#include <string>
#include <vector>

#include "framework/core/rng.h"
#include "framework/nn/native_mlp.h"
#include "framework/nn/threads.h"

namespace marl::nn {
namespace {

// A row-major product c[rows x cols] = op(a) op(b), as nn::gemm takes it.
struct Product {
  std::string name;
  bool transpose_a = false, transpose_b = false;
  int rows = 0, cols = 0, inner = 0;
};

// One agent's update products for hidden widths `hidden` and `batch` samples (uavbs N = 40:
// observation 126, 47 actions).
std::vector<Product> update_products(const std::vector<int>& hidden, int batch) {
  std::vector<int> widths{126};
  widths.insert(widths.end(), hidden.begin(), hidden.end());
  widths.push_back(47);
  std::vector<Product> products;
  const int layers = static_cast<int>(widths.size()) - 1;
  for (int layer = 0; layer < layers; ++layer) {
    const int in = widths[layer], out = widths[layer + 1];
    products.push_back({"online forward " + std::to_string(layer), false, false, 2 * batch, out, in});
    products.push_back({"target forward " + std::to_string(layer), false, false, batch, out, in});
    products.push_back({"dW " + std::to_string(layer), true, false, in, out, batch});
    if (layer > 0) products.push_back({"dx " + std::to_string(layer), false, true, batch, in, out});
  }
  return products;
}

// The same for one agent's entity network (general_cpu.toml, N = 40 slots, batch 64, E = 64,
// heads [64, 64], 21 features per slot, 6 own, 7 moves): each part a small MLP over `rows` rows
// per pass, the encoders' inputs needing no dx.
std::vector<Product> entity_products() {
  const int batch = 64, slots = 40;
  struct Part {
    std::string name;
    std::vector<int> widths;
    int rows;
    bool input_gradient;  // whether the part's input needs a gradient (dx of its first layer)
  };
  const std::vector<Part> parts = {{"own encoder", {6, 64}, batch, false},
                                   {"entity encoder", {21, 64}, batch * slots, false},
                                   {"fixed head", {192, 64, 64, 7}, batch, true},
                                   {"value head", {256, 64, 64, 1}, batch * slots, true}};
  std::vector<Product> products;
  for (const Part& part : parts)
    for (std::size_t layer = 0; layer + 1 < part.widths.size(); ++layer) {
      const int in = part.widths[layer], out = part.widths[layer + 1], rows = part.rows;
      const std::string name = part.name + " " + std::to_string(layer);
      products.push_back({name + " online forward", false, false, 2 * rows, out, in});
      products.push_back({name + " target forward", false, false, rows, out, in});
      products.push_back({name + " dW", true, false, in, out, rows});
      if (layer > 0 || part.input_gradient) products.push_back({name + " dx", false, true, rows, in, out});
    }
  return products;
}

using BlisGemm = void (*)(int transa, int transb, std::int64_t m, std::int64_t n, std::int64_t k, const float* alpha,
                          const float* a, std::int64_t rsa, std::int64_t csa, const float* b, std::int64_t rsb,
                          std::int64_t csb, const float* beta, float* c, std::int64_t rsc, std::int64_t csc);

// BLIS's typed gemm from Debian's libblis4-openmp, kept local to this benchmark (RTLD_LOCAL:
// its BLAS symbols must not replace OpenBLAS's for libtorch), or null when it is not installed.
BlisGemm load_blis() {
  for (const char* path : {"/usr/lib/x86_64-linux-gnu/blis-openmp/libblis.so.4", "libblis.so.4"}) {
    if (void* library = dlopen(path, RTLD_NOW | RTLD_LOCAL)) {
      if (auto threads = reinterpret_cast<void (*)(std::int64_t)>(dlsym(library, "bli_thread_set_num_threads")))
        threads(1);
      return reinterpret_cast<BlisGemm>(dlsym(library, "bli_sgemm"));
    }
  }
  return nullptr;
}

constexpr int kBlisTranspose = 0x08;  // BLIS_TRANSPOSE in blis.h (BLIS_NO_TRANSPOSE is 0)

void run_product(benchmark::State& state, const std::string& library, const Product& product, BlisGemm blis) {
  set_torch_threads(1);
  Rng rng(6);
  const auto random = [&](std::size_t count) {
    std::vector<float> values(count);
    for (auto& x : values) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    return values;
  };
  const int lda = product.transpose_a ? product.rows : product.inner;
  const int ldb = product.transpose_b ? product.inner : product.cols;
  const std::vector<float> a = random(static_cast<std::size_t>(product.rows) * product.inner);
  const std::vector<float> b = random(static_cast<std::size_t>(product.inner) * product.cols);
  std::vector<float> c(static_cast<std::size_t>(product.rows) * product.cols);
  const float one = 1.0f, zero = 0.0f;
  for (auto _ : state) {
    if (library == "blis") {
      blis(product.transpose_a ? kBlisTranspose : 0, product.transpose_b ? kBlisTranspose : 0, product.rows,
           product.cols, product.inner, &one, a.data(), lda, 1, b.data(), ldb, 1, &zero, c.data(), product.cols, 1);
    } else {
      gemm(library == "libxsmm" ? GemmLibrary::kLibxsmm : GemmLibrary::kBlas, product.transpose_a,
           product.transpose_b, product.rows, product.cols, product.inner, a.data(), lda, b.data(), ldb, 0.0f,
           c.data(), product.cols);
    }
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  const double flops = 2.0 * product.rows * product.cols * product.inner;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

const bool kRegistered = [] {
  const BlisGemm blis = load_blis();
  std::vector<std::string> libraries{"blas"};
  if (libxsmm_built()) libraries.push_back("libxsmm");
  if (blis != nullptr) libraries.push_back("blis");
  const std::vector<std::pair<std::string, std::vector<Product>>> sizes = {
      {"cpu preset [128,128] batch 64", update_products({128, 128}, 64)},
      {"[256,256] batch 256", update_products({256, 256}, 256)},
      {"paper [1024]x4 batch 256", update_products({1024, 1024, 1024, 1024}, 256)},
      {"entity general_cpu N=40 batch 64", entity_products()},
      {"square", {{"1024^3", false, false, 1024, 1024, 1024}}},
  };
  for (const auto& library : libraries)
    for (const auto& [size, products] : sizes)
      for (const Product& product : products) {
        const std::string name = "BM_Gemm/" + library + "/" + size + "/" + product.name + "/" +
                                 std::to_string(product.rows) + "x" + std::to_string(product.cols) + "x" +
                                 std::to_string(product.inner);
        benchmark::RegisterBenchmark(name.c_str(), [library, product, blis](benchmark::State& state) {
          run_product(state, library, product, blis);
        })->Unit(benchmark::kMicrosecond)->MinTime(0.2);
      }
  return true;
}();

}  // namespace
}  // namespace marl::nn
