#include "framework/nn/native_mlp.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

#if defined(__x86_64__)
#include <xmmintrin.h>
#endif

#if MARL_HAVE_LIBXSMM
#include <libxsmm.h>
#endif

#include "framework/core/error.h"

// The Fortran BLAS interface, which every BLAS exports (OpenBLAS, BLIS, MKL, the reference one):
// column-major, every argument by pointer. Declared here rather than through a cblas header,
// which Debian ships only with a -dev package that libtorch-dev does not pull in.
extern "C" void sgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k,
                       const float* alpha, const float* a, const int* lda, const float* b, const int* ldb,
                       const float* beta, float* c, const int* ldc);

namespace marl::nn {
namespace {

// ELU's alpha and leaky ReLU's slope, as activate() in nn.cc uses them.
constexpr float kEluAlpha = 1.0f;
constexpr float kLeakySlope = 0.01f;
// Passes over fewer rows per member than this run on the calling thread: waking the thread pool
// costs more than such a pass.
constexpr int kParallelRows = 16;

// The elementwise kernels are compiled for AVX-512, AVX2 and the baseline; the loader picks the
// best the CPU has (the build itself targets the baseline x86-64).
#define MARL_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))

MARL_VECTOR_CLONES void activate_in_place(float* __restrict values, std::size_t count, Activation activation) {
  switch (activation) {
    case Activation::kRelu:
      for (std::size_t i = 0; i < count; ++i) values[i] = values[i] > 0.0f ? values[i] : 0.0f;
      return;
    case Activation::kTanh:
      for (std::size_t i = 0; i < count; ++i) values[i] = std::tanh(values[i]);
      return;
    case Activation::kElu:
      for (std::size_t i = 0; i < count; ++i) values[i] = values[i] > 0.0f ? values[i] : kEluAlpha * std::expm1(values[i]);
      return;
    case Activation::kLeakyRelu:
      for (std::size_t i = 0; i < count; ++i) values[i] = values[i] > 0.0f ? values[i] : kLeakySlope * values[i];
      return;
  }
}

// y[row] <- f(y[row] + bias) for every row of a [rows, width] block (f the identity for the
// output layer).
MARL_VECTOR_CLONES void add_bias_and_activate(float* __restrict y, const float* __restrict bias, int rows, int width,
                                              Activation activation, bool activate) {
  for (int row = 0; row < rows; ++row) {
    float* values = y + static_cast<std::size_t>(row) * width;
    for (int column = 0; column < width; ++column) values[column] += bias[column];
    if (activate) activate_in_place(values, static_cast<std::size_t>(width), activation);
  }
}

// sums[column] = the sum over rows of values[row, column].
MARL_VECTOR_CLONES void column_sums(const float* __restrict values, int rows, int width, float* __restrict sums) {
  std::fill(sums, sums + width, 0.0f);
  for (int row = 0; row < rows; ++row) {
    const float* values_row = values + static_cast<std::size_t>(row) * width;
    for (int column = 0; column < width; ++column) sums[column] += values_row[column];
  }
}

// gradient *= activation'(x), written in terms of the activation's output y = f(x), which is
// what the forward pass kept: relu 1[y > 0]; tanh 1 - y^2; elu 1 for y > 0, else y + alpha;
// leaky relu 1 for y > 0, else the slope.
MARL_VECTOR_CLONES void multiply_by_derivative(float* __restrict gradient, const float* __restrict output,
                                               std::size_t count, Activation activation) {
  switch (activation) {
    case Activation::kRelu:
      for (std::size_t i = 0; i < count; ++i) gradient[i] = output[i] > 0.0f ? gradient[i] : 0.0f;
      return;
    case Activation::kTanh:
      for (std::size_t i = 0; i < count; ++i) gradient[i] *= 1.0f - output[i] * output[i];
      return;
    case Activation::kElu:
      for (std::size_t i = 0; i < count; ++i) gradient[i] *= output[i] > 0.0f ? 1.0f : output[i] + kEluAlpha;
      return;
    case Activation::kLeakyRelu:
      for (std::size_t i = 0; i < count; ++i) gradient[i] *= output[i] > 0.0f ? 1.0f : kLeakySlope;
      return;
  }
}

// Sets the SSE control register's flush-to-zero and denormals-are-zero bits for its lifetime
// (x86-64; elsewhere nothing).
class FlushDenormals {
 public:
#if defined(__x86_64__)
  FlushDenormals() : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | 0x8040); }
  ~FlushDenormals() { _mm_setcsr(saved_); }

 private:
  unsigned int saved_;
#endif
};

// One pass of Adam over every element, on the gradient times `scale` (per-network clipping; a
// scaled gradient is stored back, as clipping in place leaves it), and with kTarget the soft
// target update target += tau (p - target) of the new value: one pass over each array where
// clipping, Adam and the target update would take three. Memory, not arithmetic, bounds it.
template <bool kScaled, bool kTarget, typename Gradient>
[[gnu::always_inline]] inline void adam_loop(float* __restrict p, Gradient* __restrict g, float* __restrict m,
                                             float* __restrict v, std::size_t count, float scale, float beta1,
                                             float beta2, float one_minus_beta1, float one_minus_beta2,
                                             float inverse_sqrt_correction2, float eps, float step_size,
                                             float* __restrict target, float tau) {
  for (std::size_t i = 0; i < count; ++i) {
    float gradient = g[i];
    if constexpr (kScaled) {
      gradient *= scale;
      g[i] = gradient;
    }
    m[i] = m[i] * beta1 + one_minus_beta1 * gradient;
    v[i] = v[i] * beta2 + one_minus_beta2 * gradient * gradient;
    p[i] -= step_size * m[i] / (std::sqrt(v[i]) * inverse_sqrt_correction2 + eps);
    if constexpr (kTarget) target[i] += tau * (p[i] - target[i]);
  }
}

// Plain Adam (adam_step), on gradients it only reads.
MARL_VECTOR_CLONES void adam_kernel(float* p, const float* g, float* m, float* v, std::size_t count, float beta1,
                                    float beta2, float one_minus_beta1, float one_minus_beta2,
                                    float inverse_sqrt_correction2, float eps, float step_size) {
  adam_loop<false, false>(p, g, m, v, count, 1.0f, beta1, beta2, one_minus_beta1, one_minus_beta2,
                          inverse_sqrt_correction2, eps, step_size, nullptr, 0.0f);
}

// Adam with clipping (scale != 1) and a target (non-null), each when asked.
MARL_VECTOR_CLONES void adam_kernel(float* p, float* g, float* m, float* v, std::size_t count, float scale,
                                    float beta1, float beta2, float one_minus_beta1, float one_minus_beta2,
                                    float inverse_sqrt_correction2, float eps, float step_size, float* target,
                                    float tau) {
  const bool scaled = scale != 1.0f;
  if (scaled && target != nullptr)
    adam_loop<true, true>(p, g, m, v, count, scale, beta1, beta2, one_minus_beta1, one_minus_beta2,
                          inverse_sqrt_correction2, eps, step_size, target, tau);
  else if (scaled)
    adam_loop<true, false>(p, g, m, v, count, scale, beta1, beta2, one_minus_beta1, one_minus_beta2,
                           inverse_sqrt_correction2, eps, step_size, target, tau);
  else if (target != nullptr)
    adam_loop<false, true>(p, g, m, v, count, scale, beta1, beta2, one_minus_beta1, one_minus_beta2,
                           inverse_sqrt_correction2, eps, step_size, target, tau);
  else
    adam_loop<false, false>(p, g, m, v, count, scale, beta1, beta2, one_minus_beta1, one_minus_beta2,
                            inverse_sqrt_correction2, eps, step_size, target, tau);
}

// Adam's constants for step t (>= 1), as adam_kernel takes them.
struct AdamConstants {
  float beta1, beta2, one_minus_beta1, one_minus_beta2, inverse_sqrt_correction2, eps, step_size;

  AdamConstants(const AdamHyperparameters& hyper, std::int64_t step) {
    const double correction1 = 1.0 - std::pow(hyper.beta1, static_cast<double>(step));
    const double correction2 = 1.0 - std::pow(hyper.beta2, static_cast<double>(step));
    beta1 = static_cast<float>(hyper.beta1);
    beta2 = static_cast<float>(hyper.beta2);
    one_minus_beta1 = static_cast<float>(1.0 - hyper.beta1);
    one_minus_beta2 = static_cast<float>(1.0 - hyper.beta2);
    inverse_sqrt_correction2 = static_cast<float>(1.0 / std::sqrt(correction2));
    eps = static_cast<float>(hyper.eps);
    step_size = static_cast<float>(hyper.learning_rate / correction1);
  }
};

// The sum of x[i]^2: sixteen float lanes (which the compiler vectorises without reordering a
// sum) over blocks of 1,024 values, added up in double.
MARL_VECTOR_CLONES double sum_of_squares(const float* __restrict x, std::size_t count) {
  constexpr std::size_t kLanes = 16, kBlock = 1024;
  double total = 0.0;
  std::size_t i = 0;
  for (; i + kBlock <= count; i += kBlock) {
    float lanes[kLanes] = {};
    for (std::size_t offset = 0; offset < kBlock; offset += kLanes)
      for (std::size_t lane = 0; lane < kLanes; ++lane) lanes[lane] += x[i + offset + lane] * x[i + offset + lane];
    for (const float lane : lanes) total += lane;
  }
  for (; i < count; ++i) total += static_cast<double>(x[i]) * x[i];
  return total;
}

// A row-major C = op(A) op(B) is the column-major C^T = op(B)^T op(A)^T: the same memory with
// the operands swapped, so no copy or transposition is needed.
void blas_gemm(bool transpose_a, bool transpose_b, int rows, int cols, int inner, const float* a, int lda,
               const float* b, int ldb, float beta, float* c, int ldc) {
  const char trans_a = transpose_a ? 'T' : 'N', trans_b = transpose_b ? 'T' : 'N';
  const float alpha = 1.0f;
  sgemm_(&trans_b, &trans_a, &cols, &rows, &inner, &alpha, b, &ldb, a, &lda, &beta, c, &ldc);
}

#if MARL_HAVE_LIBXSMM
// The same product by a libxsmm kernel for its exact shape, strides and beta (libxsmm keeps the
// generated code in a registry: a dispatch after the first is a lookup). Column-major as above.
// libxsmm 1.17's generator transposes only its second operand, which is a (row-major op(a)), so a
// transposed b is first copied transposed into a per-thread buffer. Returns false where libxsmm
// has no kernel (the caller then uses the BLAS).
bool libxsmm_gemm(bool transpose_a, bool transpose_b, int rows, int cols, int inner, const float* a, int lda,
                  const float* b, int ldb, float beta, float* c, int ldc) {
  if (beta != 0.0f && beta != 1.0f) return false;
  if (transpose_b) {
    // op(b) = b^T: b is stored [cols x inner]; bt [inner x cols] with row stride cols.
    thread_local std::vector<float> transposed;
    transposed.resize(static_cast<std::size_t>(inner) * cols);
    libxsmm_otrans(transposed.data(), b, sizeof(float), inner, cols, ldb, cols);
    b = transposed.data();
    ldb = cols;
  }
  const libxsmm_blasint m = cols, n = rows, k = inner, lda_x = ldb, ldb_x = lda, ldc_x = ldc;
  const int flags = transpose_a ? LIBXSMM_GEMM_FLAG_TRANS_B : LIBXSMM_GEMM_FLAG_NONE;
  const float alpha = 1.0f;
  const libxsmm_smmfunction kernel = libxsmm_smmdispatch(m, n, k, &lda_x, &ldb_x, &ldc_x, &alpha, &beta, &flags, nullptr);
  if (kernel == nullptr) return false;
  kernel(b, a, c);
  return true;
}
#endif

}  // namespace

bool libxsmm_built() { return MARL_HAVE_LIBXSMM != 0; }

}  // namespace marl::nn

// For run records (blas_kernels() in framework/core/compute_threads.cc looks it up by name, as it
// does OpenBLAS's): the instruction set libxsmm generates its kernels for ("skx", "hsw", ...;
// LIBXSMM_TARGET overrides libxsmm's choice), or "" in a build without libxsmm.
extern "C" const char* marl_libxsmm_target() {
#if MARL_HAVE_LIBXSMM
  return libxsmm_get_target_arch();
#else
  return "";
#endif
}

namespace marl::nn {

GemmLibrary resolve_gemm_library(GemmLibrary library) {
  if (library == GemmLibrary::kAuto) return libxsmm_built() ? GemmLibrary::kLibxsmm : GemmLibrary::kBlas;
  if (library == GemmLibrary::kLibxsmm && !libxsmm_built())
    throw Error("\"libxsmm\": this build has no libxsmm (install libxsmm-dev, scripts/install_deps.sh, and configure "
                "again); allowed here: \"blas\", \"auto\"");
  return library;
}

GemmLibrary gemm(GemmLibrary library, bool transpose_a, bool transpose_b, int rows, int cols, int inner,
                 const float* a, int lda, const float* b, int ldb, float beta, float* c, int ldc) {
#if MARL_HAVE_LIBXSMM
  if (library == GemmLibrary::kLibxsmm &&
      libxsmm_gemm(transpose_a, transpose_b, rows, cols, inner, a, lda, b, ldb, beta, c, ldc))
    return GemmLibrary::kLibxsmm;
#else
  (void)library;
#endif
  blas_gemm(transpose_a, transpose_b, rows, cols, inner, a, lda, b, ldb, beta, c, ldc);
  return GemmLibrary::kBlas;
}

NativeBatchedMlp::NativeBatchedMlp(int members, MlpShape shape, Activation activation, GemmLibrary gemm)
    : members_(members),
      shape_(std::move(shape)),
      activation_(activation),
      gemm_(resolve_gemm_library(gemm)),
      widths_(shape_.widths()) {
  if (members_ < 1) throw Error(fmt::format("NativeBatchedMlp: members must be >= 1, got {}", members_));
  for (const int width : widths_)
    if (width < 1) throw Error(fmt::format("NativeBatchedMlp: every layer width must be >= 1, got {}", width));
}

std::int64_t NativeBatchedMlp::weight_size(int layer) const {
  return static_cast<std::int64_t>(width(layer)) * width(layer + 1);
}

namespace {

// Sizes the workspace of a forward pass over `rows` rows per member.
void prepare_forward(const NativeBatchedMlp& net, const MlpTensors& parameters, int rows, MlpWorkspace& workspace) {
  const int layers = net.num_layers();
  if (static_cast<int>(parameters.weights.size()) != layers || static_cast<int>(parameters.biases.size()) != layers)
    throw Error(fmt::format("NativeBatchedMlp: {} layers, given parameters for {}", layers, parameters.weights.size()));
  workspace.outputs.resize(static_cast<std::size_t>(layers));
  workspace.rows = rows;
  for (int layer = 0; layer < layers; ++layer) {
    const std::size_t size = static_cast<std::size_t>(net.members()) * rows * net.width(layer + 1);
    if (workspace.outputs[layer].size() < size) workspace.outputs[layer].resize(size);
  }
}

}  // namespace

void NativeBatchedMlp::forward_member(const MlpTensors& parameters, const float* input, int rows,
                                      MlpWorkspace& workspace, int member) const {
  const int layers = num_layers();
  const float* x = input + static_cast<std::size_t>(member) * rows * width(0);
  for (int layer = 0; layer < layers; ++layer) {
    const int in = width(layer), out = width(layer + 1);
    float* y = workspace.outputs[layer].data() + static_cast<std::size_t>(member) * rows * out;
    const float* bias = parameters.biases[layer] + static_cast<std::size_t>(member) * out;
    // y <- x W, then the bias and the activation in one pass over y.
    gemm(gemm_, false, false, rows, out, in, x, in, parameters.weights[layer] + member * weight_size(layer), out, 0.0f, y, out);
    add_bias_and_activate(y, bias, rows, out, activation_, /*activate=*/layer + 1 < layers);
    x = y;
  }
}

const float* NativeBatchedMlp::forward(const MlpTensors& parameters, const float* input, int rows,
                                       MlpWorkspace& workspace) const {
  prepare_forward(*this, parameters, rows, workspace);
  // Members are independent: with several threads each runs on its own (the BLAS sees it is
  // inside a parallel region and stays single-threaded), which uses the cores far better than
  // threading each small matrix product. Small passes (acting) stay on the calling thread.
#pragma omp parallel for schedule(static) if (members_ > 1 && rows >= kParallelRows)
  for (int member = 0; member < members_; ++member) forward_member(parameters, input, rows, workspace, member);
  return workspace.outputs.back().data();
}

void NativeBatchedMlp::forward_pair(const MlpTensors& first_parameters, const float* first_input, int first_rows,
                                    MlpWorkspace& first_workspace, const MlpTensors& second_parameters,
                                    const float* second_input, int second_rows, MlpWorkspace& second_workspace) const {
  prepare_forward(*this, first_parameters, first_rows, first_workspace);
  prepare_forward(*this, second_parameters, second_rows, second_workspace);
  // The passes may differ in size (an online pass over [s; s'] against a target pass over s'):
  // threads take the next member as they finish, the larger pass's first.
  const int tasks = 2 * members_;
  const bool first_larger = first_rows >= second_rows;
#pragma omp parallel for schedule(dynamic, 1) if (std::min(first_rows, second_rows) >= kParallelRows)
  for (int task = 0; task < tasks; ++task) {
    const bool first = (task < members_) == first_larger;
    const int member = task % members_;
    if (first) forward_member(first_parameters, first_input, first_rows, first_workspace, member);
    else forward_member(second_parameters, second_input, second_rows, second_workspace, member);
  }
}

void NativeBatchedMlp::backward(const MlpTensors& parameters, const float* input, int rows,
                                const MlpWorkspace& workspace, std::span<const float> grad_output,
                                const MlpTensors& gradients, std::span<double> member_norms) const {
  const int layers = num_layers();
  const int forward_rows = workspace.rows;
  if (rows > forward_rows || static_cast<int>(workspace.outputs.size()) != layers)
    throw Error(fmt::format("NativeBatchedMlp: backward over {} rows needs a forward pass over at least as many (had {})",
                            rows, forward_rows));
  const std::size_t output_size = static_cast<std::size_t>(rows) * width(layers);
  if (grad_output.size() != static_cast<std::size_t>(members_) * output_size)
    throw Error(fmt::format("NativeBatchedMlp: grad_output has {} values, expected {}", grad_output.size(),
                            static_cast<std::size_t>(members_) * output_size));
  if (!member_norms.empty() && member_norms.size() != static_cast<std::size_t>(members_))
    throw Error(fmt::format("NativeBatchedMlp: {} norms for {} members", member_norms.size(), members_));
  int widest = 0;
  for (const int width : widths_) widest = std::max(widest, width);
  // The workspace's scratch is logically part of this pass, not of the cached forward; each
  // member has its own, so that members can run in parallel.
  auto& scratch = const_cast<MlpWorkspace&>(workspace);
  const std::size_t scratch_size = static_cast<std::size_t>(rows) * widest;
  scratch.gradient.resize(scratch_size * members_);
  scratch.next_gradient.resize(scratch_size * members_);
#pragma omp parallel for schedule(static) if (members_ > 1 && rows >= kParallelRows)
  for (int member = 0; member < members_; ++member) {
    float* g = scratch.gradient.data() + member * scratch_size;
    float* next = scratch.next_gradient.data() + member * scratch_size;
    std::copy_n(grad_output.data() + member * output_size, output_size, g);
    for (int layer = layers - 1; layer >= 0; --layer) {
      const int in = width(layer), out = width(layer + 1);
      // The layer's input: the network input, or the previous layer's (activated) output.
      const float* x = layer == 0 ? input + static_cast<std::size_t>(member) * forward_rows * in
                                  : workspace.outputs[layer - 1].data() + static_cast<std::size_t>(member) * forward_rows * in;
      // dW = x^T g, db = the column sums of g.
      gemm(gemm_, true, false, in, out, rows, x, in, g, out, 0.0f, gradients.weights[layer] + member * weight_size(layer), out);
      column_sums(g, rows, out, gradients.biases[layer] + static_cast<std::size_t>(member) * out);
      if (layer == 0) break;
      // dx = g W^T, then through the previous layer's activation.
      gemm(gemm_, false, true, rows, in, out, g, out, parameters.weights[layer] + member * weight_size(layer), out, 0.0f, next, in);
      multiply_by_derivative(next, x, static_cast<std::size_t>(rows) * in, activation_);
      std::swap(g, next);
    }
    if (!member_norms.empty()) {
      double squared = 0.0;
      for (int layer = 0; layer < layers; ++layer) {
        squared += sum_of_squares(gradients.weights[layer] + member * weight_size(layer), weight_size(layer));
        squared += sum_of_squares(gradients.biases[layer] + member * bias_size(layer), bias_size(layer));
      }
      member_norms[member] = std::sqrt(squared);
    }
  }
}

void NativeBatchedMlp::finish_update(std::span<const float> scales, std::span<const AdamSlot> adam,
                                     const AdamHyperparameters& hyper, const MlpTensors* target,
                                     const MlpTensors& online, float tau) const {
  if (!scales.empty() && scales.size() != static_cast<std::size_t>(members_))
    throw Error(fmt::format("NativeBatchedMlp: {} scales for {} members", scales.size(), members_));
  // Nothing may throw inside the parallel region: check what adam_step would refuse first.
  for (const AdamSlot& slot : adam)
    if (slot.step < 1 || slot.member_size < 0)
      throw Error(fmt::format("NativeBatchedMlp: an Adam slot with step {} and {} floats per member", slot.step,
                              slot.member_size));
  // Which slots are this network's layers (they are clipped, and have a target), and where each
  // one's target is. Slots of other parameters are stepped alone.
  struct SlotTarget {
    bool network = false;
    float* target = nullptr;
  };
  std::vector<SlotTarget> slot_targets(adam.size());
  for (std::size_t index = 0; index < adam.size(); ++index) {
    for (int layer = 0; layer < num_layers(); ++layer) {
      const std::size_t l = static_cast<std::size_t>(layer);
      if (adam[index].values == online.weights[l])
        slot_targets[index] = {true, target != nullptr ? target->weights[l] : nullptr};
      else if (adam[index].values == online.biases[l])
        slot_targets[index] = {true, target != nullptr ? target->biases[l] : nullptr};
    }
  }
  const auto network_slots = std::count_if(slot_targets.begin(), slot_targets.end(),
                                           [](const SlotTarget& slot) { return slot.network; });
  if (target != nullptr && network_slots != 2 * num_layers())
    throw Error(fmt::format("NativeBatchedMlp: {} of the network's {} tensors have an Adam slot; the target update "
                            "needs them all", network_slots, 2 * num_layers()));
#pragma omp parallel for schedule(static) if (members_ > 1)
  for (int member = 0; member < members_; ++member) {
    const FlushDenormals flush;  // as adam_step
    for (std::size_t index = 0; index < adam.size(); ++index) {
      const AdamSlot& slot = adam[index];
      const std::int64_t offset = member * slot.member_size;
      const float scale = slot_targets[index].network && !scales.empty() ? scales[member] : 1.0f;
      float* slot_target = slot_targets[index].target != nullptr ? slot_targets[index].target + offset : nullptr;
      const AdamConstants c(hyper, slot.step);
      adam_kernel(slot.values + offset, slot.gradients + offset, slot.first_moment + offset,
                  slot.second_moment + offset, static_cast<std::size_t>(slot.member_size), scale, c.beta1, c.beta2,
                  c.one_minus_beta1, c.one_minus_beta2, c.inverse_sqrt_correction2, c.eps, c.step_size, slot_target,
                  tau);
    }
  }
}

void adam_step(std::span<float> parameters, std::span<const float> gradients, std::span<float> first_moment,
               std::span<float> second_moment, std::int64_t step, const AdamHyperparameters& hyper) {
  const std::size_t count = parameters.size();
  if (gradients.size() != count || first_moment.size() != count || second_moment.size() != count)
    throw Error("adam_step: parameters, gradients and moments must have the same size");
  if (step < 1) throw Error(fmt::format("adam_step: step must be >= 1, got {}", step));
  const AdamConstants c(hyper, step);
  // Denormal moments (a gradient that stayed near zero for thousands of steps) cost a hundred
  // times a normal value's arithmetic; they are flushed to zero while the step runs. What that
  // changes is below 1.2e-38 and vanishes against eps in the step.
  // Chunks of a large array run on the thread pool (elements are independent).
  constexpr std::size_t kChunk = 1 << 15;
  const auto chunks = static_cast<std::int64_t>((count + kChunk - 1) / kChunk);
#pragma omp parallel for schedule(static) if (chunks > 1)
  for (std::int64_t chunk = 0; chunk < chunks; ++chunk) {
    const FlushDenormals flush;  // per thread: the control register is
    const std::size_t begin = static_cast<std::size_t>(chunk) * kChunk, size = std::min(kChunk, count - begin);
    adam_kernel(parameters.data() + begin, gradients.data() + begin, first_moment.data() + begin,
                second_moment.data() + begin, size, c.beta1, c.beta2, c.one_minus_beta1, c.one_minus_beta2,
                c.inverse_sqrt_correction2, c.eps, c.step_size);
  }
}

}  // namespace marl::nn
