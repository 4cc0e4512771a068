#pragma once
// A torch-free batched MLP for the CPU: forward and backward passes of M independent MLPs on raw
// float arrays, each layer one matrix product per member (libxsmm's or the BLAS's, see
// GemmLibrary), and a fused Adam step.
//
// Why: libtorch spends microseconds of dispatch, allocation and autograd bookkeeping on every
// operation. For the small networks of a reinforcement-learning update (two 128-wide layers,
// batch 64) that overhead, not the arithmetic, is the update's cost. Here an update is a fixed
// sequence of sgemm calls into buffers allocated once, with the elementwise work (bias,
// activation, its derivative) done in plain loops.
//
// The layout is BatchedMlp's, so the same memory serves both: for layer l with in_l inputs and
// out_l outputs, the weights are [M, in_l, out_l] and the biases [M, out_l] ([M, 1, out_l] in
// BatchedMlp), row-major. tests/nn/test_native_mlp.cc checks outputs and gradients against
// libtorch's autograd on the same parameters.

#include <cstdint>
#include <span>
#include <vector>

#include "framework/nn/mlp_shape.h"

namespace marl::nn {

// Who computes the native MLP's matrix products (network.native_gemm):
//   kBlas     the BLAS's sgemm: OpenBLAS, the library libtorch loads.
//   kLibxsmm  libxsmm's just-in-time kernels for small matrices (Debian's libxsmm-dev; a build
//             without it refuses this choice). A product it has no kernel for goes to the BLAS.
//   kAuto     libxsmm where the build has it, else the BLAS.
// Why libxsmm: OpenBLAS 0.3.21 does not know this project's CPUs (AMD Zen 5) and runs its AVX2
// kernels, and for the skinny products of a small network (a 47-wide output layer, a 126-wide
// input) it packs and blocks for large ones; libxsmm generates AVX-512 code for the exact shape.
// Measured per shape in benchmarks/nn/bench_gemm.cc (docs/performance.md).
enum class GemmLibrary { kAuto, kBlas, kLibxsmm };

// Whether this build has libxsmm.
bool libxsmm_built();
// kAuto resolved for this build (kBlas or kLibxsmm); an explicit choice is returned as it is,
// after checking that the build has it (Error otherwise).
GemmLibrary resolve_gemm_library(GemmLibrary library);

// Row-major single-precision matrix product:
// c[rows x cols] = op(a)[rows x inner] * op(b)[inner x cols] + beta * c, where op transposes
// when asked; lda, ldb and ldc are the row strides of a, b and c as stored. `library` is kBlas
// or kLibxsmm (resolve_gemm_library); libxsmm takes beta 0 or 1, other betas go to the BLAS.
// Returns the library that computed it.
GemmLibrary gemm(GemmLibrary library, bool transpose_a, bool transpose_b, int rows, int cols, int inner, const float* a,
          int lda, const float* b, int ldb, float beta, float* c, int ldc);

// Where the parameters (or their gradients) of M batched MLPs are: one pointer per layer to the
// weights [M, in, out] and one to the biases [M, out].
struct MlpTensors {
  std::vector<float*> weights;
  std::vector<float*> biases;
};

// Every layer's output of one forward pass, kept for the backward pass, and the backward pass's
// scratch. Sized on first use and reused: an update allocates nothing once warm.
struct MlpWorkspace {
  std::vector<std::vector<float>> outputs;  // per layer: [M, rows, out], after the activation
  std::vector<float> gradient, next_gradient;
  int rows = 0;
};

// Adam (Kingma and Ba), as torch::optim::Adam computes it with no weight decay and no amsgrad:
//   m <- beta1 m + (1 - beta1) g,  v <- beta2 v + (1 - beta2) g^2,
//   p <- p - lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps),
// over one contiguous array of parameters, `step` being t after this step (>= 1).
// The learning rate has no default here: it is the learner's parameter, passed from its config.
// The betas and eps are libtorch's AdamOptions defaults, which every marl learner builds with.
struct AdamHyperparameters {
  explicit AdamHyperparameters(double learning_rate_of_config) : learning_rate(learning_rate_of_config) {}
  double learning_rate;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
};

// One tensor of parameters an Adam optimiser steps, member-major ([M, ...]), with its gradients
// and moments, and the step this update takes (made by nn::native_adam_slots, torch_modules.h).
struct AdamSlot {
  float* values = nullptr;
  float* gradients = nullptr;  // scaled in place by finish_update's clipping
  float* first_moment = nullptr;
  float* second_moment = nullptr;
  std::int64_t size = 0;         // floats in all
  std::int64_t member_size = 0;  // floats per member
  std::int64_t step = 1;         // t of this step (>= 1)
};

class NativeBatchedMlp {
 public:
  // `gemm` is resolved here (resolve_gemm_library): kLibxsmm in a build without it throws.
  NativeBatchedMlp(int members, MlpShape shape, Activation activation, GemmLibrary gemm);

  int members() const { return members_; }
  GemmLibrary gemm_library() const { return gemm_; }
  const MlpShape& shape() const { return shape_; }
  int num_layers() const { return static_cast<int>(widths_.size()) - 1; }
  int width(int layer_boundary) const { return widths_.at(static_cast<std::size_t>(layer_boundary)); }

  // input [M, rows, in] -> the output layer's values [M, rows, out] (a pointer into workspace).
  // Every layer's output stays in the workspace for backward().
  const float* forward(const MlpTensors& parameters, const float* input, int rows, MlpWorkspace& workspace) const;
  // Two forward passes of networks of this shape (an update's online and target network) in one
  // parallel region: each wake-up of the thread pool costs tens of microseconds.
  void forward_pair(const MlpTensors& first_parameters, const float* first_input, int first_rows,
                    MlpWorkspace& first_workspace, const MlpTensors& second_parameters, const float* second_input,
                    int second_rows, MlpWorkspace& second_workspace) const;

  // The gradients of a loss with respect to every parameter, written (not accumulated) into
  // `gradients`, for the first `rows` rows of each member of the latest forward() on `input`
  // (rows <= the forward's rows: a forward over [s; s'] serves a loss on s alone).
  // grad_output [M, rows, out] is dLoss/dOutput for those rows.
  // With `member_norms` (M values) it also gives each member's gradient L2 norm over all its
  // layers, summed in double while the gradients are still in cache.
  void backward(const MlpTensors& parameters, const float* input, int rows, const MlpWorkspace& workspace,
                std::span<const float> grad_output, const MlpTensors& gradients,
                std::span<double> member_norms = {}) const;

  // The rest of an update, member by member in one parallel region, one pass over each of
  // member m's slots: the Adam step on its gradients times scales[m] (per-network clipping;
  // empty: none) and, with a target, target <- target + tau * (online - target). `online` names
  // the slots that are this network's layers: only those are clipped and have a target (with a
  // target, every layer needs its slots). The gradients in memory are left unscaled.
  void finish_update(std::span<const float> scales, std::span<const AdamSlot> adam, const AdamHyperparameters& hyper,
                     const MlpTensors* target, const MlpTensors& online, float tau) const;

  // Floats in one member's layer-l weights (in * out) and biases (out).
  std::int64_t weight_size(int layer) const;
  std::int64_t bias_size(int layer) const { return width(layer + 1); }

 private:
  // Member `member`'s layers, one after the other, into the (sized) workspace.
  void forward_member(const MlpTensors& parameters, const float* input, int rows, MlpWorkspace& workspace,
                      int member) const;

  int members_;
  MlpShape shape_;
  Activation activation_;
  GemmLibrary gemm_;  // resolved: kBlas or kLibxsmm
  std::vector<int> widths_;
};

// One Adam step (AdamHyperparameters above) over one contiguous array.
void adam_step(std::span<float> parameters, std::span<const float> gradients, std::span<float> first_moment,
               std::span<float> second_moment, std::int64_t step, const AdamHyperparameters& hyper);

}  // namespace marl::nn
