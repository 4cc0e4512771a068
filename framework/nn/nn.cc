// The one torch translation unit of framework/nn (torch headers are slow to compile, so the
// batched MLP, the helpers, serialisation and thread control share it).

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/Parallel.h>
#include <torch/version.h>
#include <torch/torch.h>


#include <algorithm>

#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "framework/core/compute_threads.h"
#include "framework/core/error.h"
#include "framework/nn/mlp_shape.h"
#include "framework/nn/threads.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {
namespace {

std::string shape_text(at::IntArrayRef sizes) {
  std::ostringstream text;
  text << sizes;
  return text.str();
}

// c10::Error messages carry a C++ backtrace; users need only the first part.
std::string torch_message(const c10::Error& error) { return error.what_without_backtrace(); }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Threads

void set_torch_threads(int threads) {
  if (threads < 1) throw Error("torch threads must be >= 1, got " + std::to_string(threads));
  at::set_num_threads(threads);
}

int torch_threads() { return at::get_num_threads(); }

// The framework core sets threads through this backend (framework/core/compute_threads.h), so
// that it links no libtorch itself.
const bool kComputeThreadsBackendInstalled = [] {
  install_compute_threads_backend({[](int threads) { set_torch_threads(threads); }, [] { return torch_threads(); }});
  return true;
}();

// ---------------------------------------------------------------------------------------------
// Export

ExportedLayers export_layers(const BatchedMlpImpl& net) {
  ExportedLayers out;
  out.widths = net.options().shape.widths();
  const auto host = [](const torch::Tensor& tensor) {
    const torch::Tensor values = tensor.detach().to(torch::kCPU, torch::kFloat).contiguous();
    return std::vector<float>(values.data_ptr<float>(), values.data_ptr<float>() + values.numel());
  };
  for (int layer = 0; layer < net.num_layers(); ++layer) {
    out.weights.push_back(host(net.weight(layer)));
    out.biases.push_back(host(net.bias(layer)));
  }
  return out;
}

ExportedNetwork export_network(const BatchedMlpImpl& net, const std::string& role, bool agent_id_input) {
  ExportedNetwork out;
  out.role = role;
  out.members = net.members();
  out.agent_id_input = agent_id_input;
  out.activation = std::string(activation_name(net.options().activation));
  out.parts["layers"] = export_layers(net);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Activations

torch::Tensor activate(const torch::Tensor& values, Activation activation) {
  switch (activation) {
    case Activation::kRelu: return torch::relu(values);
    case Activation::kTanh: return torch::tanh(values);
    case Activation::kElu: return torch::elu(values);
    case Activation::kLeakyRelu: return torch::leaky_relu(values, 0.01);
  }
  throw Error("activate: unknown activation");
}

void activate_(torch::Tensor& values, Activation activation) {
  switch (activation) {
    case Activation::kRelu: values.relu_(); return;
    case Activation::kTanh: values.tanh_(); return;
    case Activation::kElu: torch::elu_(values); return;
    case Activation::kLeakyRelu: torch::leaky_relu_(values, 0.01); return;
  }
  throw Error("activate_: unknown activation");
}

// ---------------------------------------------------------------------------------------------
// BatchedMlp

BatchedMlpImpl::BatchedMlpImpl(BatchedMlpOptions options) : options_(std::move(options)) {
  if (options_.members < 1) throw Error("BatchedMlp: members must be >= 1, got " + std::to_string(options_.members));
  for (const int width : options_.shape.widths())
    if (width < 1) throw Error("BatchedMlp: every layer width must be >= 1, got " + std::to_string(width));
  reset();
}

void BatchedMlpImpl::reset() {
  weights_.clear();
  biases_.clear();
  const std::vector<int> widths = options_.shape.widths();
  const std::int64_t members = options_.members;
  for (std::size_t layer = 0; layer + 1 < widths.size(); ++layer) {
    const std::string index = std::to_string(layer);
    weights_.push_back(register_parameter("weight" + index, torch::empty({members, widths[layer], widths[layer + 1]})));
    biases_.push_back(register_parameter("bias" + index, torch::empty({members, 1, widths[layer + 1]})));
  }
  reset_parameters(options_.seed);
}

void BatchedMlpImpl::reset_parameters(std::uint64_t seed) {
  torch::NoGradGuard no_grad;
  // A private generator: torch::manual_seed would reseed the process-wide generator that every
  // other component (dropout, other networks) draws from.
  at::Generator generator = at::detail::createCPUGenerator(seed);
  for (std::size_t layer = 0; layer < weights_.size(); ++layer) {
    const double fan_in = static_cast<double>(weights_[layer].size(1));
    // kaiming_uniform(a = sqrt(5)): gain sqrt(2 / (1 + 5)), bound gain * sqrt(3 / fan_in) = 1 / sqrt(fan_in).
    const double bound = 1.0 / std::sqrt(fan_in);
    // Drawn on the CPU (the generator is a CPU one) and copied, so this also works after to(device).
    const auto draw = [&](const torch::Tensor& like) {
      return torch::empty(like.sizes(), torch::TensorOptions().dtype(like.dtype())).uniform_(-bound, bound, generator);
    };
    weights_[layer].copy_(draw(weights_[layer]));
    biases_[layer].copy_(draw(biases_[layer]));
  }
}

torch::Tensor BatchedMlpImpl::forward(const torch::Tensor& input) {
  const std::int64_t members = options_.members;
  const std::int64_t input_dim = options_.shape.input_dim;
  torch::Tensor x;
  if (input.dim() == 2 && input.size(1) == input_dim) {
    x = input.unsqueeze(0).expand({members, input.size(0), input_dim});
  } else if (input.dim() == 3 && input.size(0) == members && input.size(2) == input_dim) {
    x = input;
  } else {
    throw Error("BatchedMlp: input has shape " + shape_text(input.sizes()) + ", expected [" +
                std::to_string(members) + ", batch, " + std::to_string(input_dim) + "] or [batch, " +
                std::to_string(input_dim) + "]");
  }
  const std::size_t last = weights_.size() - 1;
  for (std::size_t layer = 0; layer <= last; ++layer) {
    // bias [M, 1, out] broadcasts over the batch: x <- bias + x @ weight, one call for all members.
    x = torch::baddbmm(biases_[layer], x, weights_[layer]);
    if (layer != last) activate_(x, options_.activation);
  }
  return x;
}

namespace {

float* native_pointer(const torch::Tensor& tensor, const char* what) {
  if (!tensor.device().is_cpu() || tensor.scalar_type() != torch::kFloat || !tensor.is_contiguous())
    throw Error(std::string("BatchedMlp: the native kernels need contiguous float ") + what + " on the CPU");
  return tensor.data_ptr<float>();
}

}  // namespace

void make_online_and_target(const BatchedMlpOptions& options, const torch::Device& device, BatchedMlp& online,
                            BatchedMlp& target) {
  online = BatchedMlp(options);
  target = BatchedMlp(options);
  hard_copy(*target, *online);
  online->to(device);
  target->to(device);
  for (auto& parameter : target->parameters()) parameter.set_requires_grad(false);
}

torch::Tensor agent_network_forward(BatchedMlpImpl& net, const torch::Tensor& observations, bool shared) {
  if (!shared) return net.forward(observations);
  const auto agents = observations.size(0), batch = observations.size(1);
  const torch::Tensor ids = torch::eye(agents, observations.options()).unsqueeze(1).expand({agents, batch, agents});
  const torch::Tensor input = torch::cat({observations, ids}, -1).reshape({1, agents * batch, -1});
  return net.forward(input).reshape({agents, batch, -1});
}

MlpTensors native_parameters(BatchedMlpImpl& net) {
  MlpTensors views;
  for (int layer = 0; layer < net.num_layers(); ++layer) {
    views.weights.push_back(native_pointer(net.weight(layer), "weights"));
    views.biases.push_back(native_pointer(net.bias(layer), "biases"));
  }
  return views;
}

MlpTensors native_gradients(BatchedMlpImpl& net) {
  MlpTensors views;
  const auto gradient_of = [](torch::Tensor parameter) {  // a handle: its grad is the parameter's
    if (!parameter.grad().defined()) parameter.mutable_grad() = torch::zeros_like(parameter);
    return native_pointer(parameter.grad(), "gradients");
  };
  for (int layer = 0; layer < net.num_layers(); ++layer) {
    views.weights.push_back(gradient_of(net.weight(layer)));
    views.biases.push_back(gradient_of(net.bias(layer)));
  }
  return views;
}

void BatchedMlpImpl::pretty_print(std::ostream& stream) const {
  stream << "marl::nn::BatchedMlp(members=" << options_.members << ", " << options_.shape.input_dim << " -> [";
  for (std::size_t i = 0; i < options_.shape.hidden.size(); ++i)
    stream << (i ? ", " : "") << options_.shape.hidden[i];
  stream << "] -> " << options_.shape.output_dim << ", " << activation_name(options_.activation) << ")";
}

// ---------------------------------------------------------------------------------------------
// Target network updates

namespace {

void check_same_tensors(const std::vector<torch::Tensor>& target, const std::vector<torch::Tensor>& online,
                        const char* what, const char* operation) {
  if (target.size() != online.size())
    throw Error(std::string(operation) + ": target has " + std::to_string(target.size()) + " " + what +
                ", online " + std::to_string(online.size()));
  for (std::size_t i = 0; i < target.size(); ++i)
    if (!target[i].sizes().equals(online[i].sizes()))
      throw Error(std::string(operation) + ": " + what + " " + std::to_string(i) + " has shape " +
                  shape_text(target[i].sizes()) + " in the target but " + shape_text(online[i].sizes()) +
                  " in the online network");
}

}  // namespace

void soft_update(torch::nn::Module& target, const torch::nn::Module& online, double tau) {
  if (!(tau >= 0.0 && tau <= 1.0)) throw Error("soft_update: tau must be in [0, 1], got " + std::to_string(tau));
  const std::vector<torch::Tensor> target_parameters = target.parameters();
  const std::vector<torch::Tensor> online_parameters = online.parameters();
  const std::vector<torch::Tensor> target_buffers = target.buffers();
  const std::vector<torch::Tensor> online_buffers = online.buffers();
  check_same_tensors(target_parameters, online_parameters, "parameters", "soft_update");
  check_same_tensors(target_buffers, online_buffers, "buffers", "soft_update");
  torch::NoGradGuard no_grad;
  // lerp: target + tau * (online - target) = tau * online + (1 - tau) * target.
  for (std::size_t i = 0; i < target_parameters.size(); ++i)
    target_parameters[i].lerp_(online_parameters[i], tau);
  for (std::size_t i = 0; i < target_buffers.size(); ++i) target_buffers[i].copy_(online_buffers[i]);
}

void hard_copy(torch::nn::Module& target, const torch::nn::Module& online) {
  const std::vector<torch::Tensor> target_parameters = target.parameters();
  const std::vector<torch::Tensor> online_parameters = online.parameters();
  const std::vector<torch::Tensor> target_buffers = target.buffers();
  const std::vector<torch::Tensor> online_buffers = online.buffers();
  check_same_tensors(target_parameters, online_parameters, "parameters", "hard_copy");
  check_same_tensors(target_buffers, online_buffers, "buffers", "hard_copy");
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < target_parameters.size(); ++i) target_parameters[i].copy_(online_parameters[i]);
  for (std::size_t i = 0; i < target_buffers.size(); ++i) target_buffers[i].copy_(online_buffers[i]);
}

// ---------------------------------------------------------------------------------------------
// Masked action helpers

namespace {

// The mask as bool, after checking its shape and that no row is all-illegal.
torch::Tensor legal_mask(const torch::Tensor& logits, const torch::Tensor& mask, const char* operation) {
  if (!logits.sizes().equals(mask.sizes()))
    throw Error(std::string(operation) + ": logits have shape " + shape_text(logits.sizes()) + " but the mask " +
                shape_text(mask.sizes()));
  if (logits.dim() < 1 || logits.size(-1) == 0)
    throw Error(std::string(operation) + ": logits need a non-empty action dimension");
  torch::Tensor legal = mask.to(torch::kBool);
  // An all-illegal row would make argmax pick an illegal action and softmax return NaN.
  if (legal.numel() > 0 && !legal.any(-1).all().item<bool>())
    throw Error(std::string(operation) + ": a row of the action mask has no legal action");
  return legal;
}

}  // namespace

torch::Tensor mask_logits(const torch::Tensor& logits, const torch::Tensor& mask) {
  const torch::Tensor legal = legal_mask(logits, mask, "mask_logits");
  return logits.masked_fill(legal.logical_not(), -std::numeric_limits<double>::infinity());
}

torch::Tensor masked_argmax(const torch::Tensor& logits, const torch::Tensor& mask) {
  return mask_logits(logits, mask).argmax(-1);
}

torch::Tensor masked_max(const torch::Tensor& logits, const torch::Tensor& mask) {
  return std::get<0>(mask_logits(logits, mask).max(-1));
}

torch::Tensor masked_softmax(const torch::Tensor& logits, const torch::Tensor& mask) {
  // exp(-inf - max) is exactly 0, and masked_fill passes no gradient to the filled entries.
  return torch::softmax(mask_logits(logits, mask), -1);
}

torch::Tensor masked_log_softmax(const torch::Tensor& logits, const torch::Tensor& mask) {
  return torch::log_softmax(mask_logits(logits, mask), -1);
}

torch::Tensor masked_entropy(const torch::Tensor& logits, const torch::Tensor& mask) {
  const torch::Tensor legal = legal_mask(logits, mask, "masked_entropy");
  const torch::Tensor log_probabilities =
      torch::log_softmax(logits.masked_fill(legal.logical_not(), -std::numeric_limits<double>::infinity()), -1);
  // Zero the -inf entries before multiplying: 0 * -inf would be NaN in value and gradient.
  const torch::Tensor safe_log_probabilities = log_probabilities.masked_fill(legal.logical_not(), 0.0);
  return -(safe_log_probabilities.exp() * safe_log_probabilities).masked_fill(legal.logical_not(), 0.0).sum(-1);
}

std::int64_t parameter_count(const torch::nn::Module& module) {
  std::int64_t count = 0;
  for (const torch::Tensor& parameter : module.parameters()) count += parameter.numel();
  return count;
}

std::int64_t first_non_finite_row(const torch::Tensor& values) {
  if (!values.defined() || values.numel() == 0) return -1;
  torch::NoGradGuard no_grad;
  if (values.dim() == 0) return std::isfinite(values.item<double>()) ? -1 : 0;
  const torch::Tensor bad = torch::isfinite(values.detach()).logical_not().reshape({values.size(0), -1}).any(1);
  const torch::Tensor rows = bad.nonzero();
  return rows.size(0) == 0 ? -1 : rows[0][0].item<std::int64_t>();
}

double row_abs_max(const torch::Tensor& values, std::int64_t row) {
  torch::NoGradGuard no_grad;
  const torch::Tensor slice = values.dim() == 0 ? values.detach() : values.detach().select(0, row);
  return slice.numel() == 0 ? 0.0 : slice.abs().max().item<double>();
}

// ---------------------------------------------------------------------------------------------
// Serialisation

namespace {

std::vector<std::uint8_t> archive_bytes(torch::serialize::OutputArchive& archive) {
  std::ostringstream stream(std::ios::binary);
  archive.save_to(stream);
  const std::string bytes = std::move(stream).str();
  return std::vector<std::uint8_t>(bytes.begin(), bytes.end());
}

void open_archive(torch::serialize::InputArchive& archive, std::span<const std::uint8_t> bytes, const char* what) {
  if (bytes.empty()) throw Error(std::string("cannot load ") + what + ": no data");
  try {
    archive.load_from(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  } catch (const c10::Error& error) {
    throw Error(std::string("cannot load ") + what + ": the data is not a torch archive (" + torch_message(error) + ")");
  }
}

// Reads every tensor of `module` (recursively) from `archive` into `loaded`, checking names,
// shapes and dtypes, without changing the module.
void read_module_tensors(const torch::nn::Module& module, torch::serialize::InputArchive& archive,
                         const std::string& prefix, std::vector<std::pair<torch::Tensor, torch::Tensor>>& loaded) {
  const auto read_all = [&](const torch::OrderedDict<std::string, torch::Tensor>& tensors, bool is_buffer) {
    for (const auto& item : tensors) {
      const std::string name = prefix + item.key();
      torch::Tensor value;
      if (!archive.try_read(item.key(), value, is_buffer))
        throw Error("cannot load network: " + std::string(is_buffer ? "buffer '" : "parameter '") + name +
                    "' is missing from the saved data");
      if (!value.sizes().equals(item.value().sizes()) || value.dtype() != item.value().dtype())
        throw Error("cannot load network: '" + name + "' is " + shape_text(value.sizes()) + " " +
                    std::string(value.dtype().name()) + " in the saved data but " +
                    shape_text(item.value().sizes()) + " " + std::string(item.value().dtype().name()) + " here");
      loaded.emplace_back(item.value(), value);
    }
  };
  read_all(module.named_parameters(/*recurse=*/false), false);
  read_all(module.named_buffers(/*recurse=*/false), true);
  for (const auto& child : module.named_children()) {
    torch::serialize::InputArchive child_archive;
    if (!archive.try_read(child.key(), child_archive))
      throw Error("cannot load network: submodule '" + prefix + child.key() + "' is missing from the saved data");
    read_module_tensors(*child.value(), child_archive, prefix + child.key() + ".", loaded);
  }
}

}  // namespace

std::vector<std::uint8_t> save_module_bytes(const torch::nn::Module& module) {
  torch::serialize::OutputArchive archive;
  module.save(archive);
  return archive_bytes(archive);
}

void load_module_bytes(torch::nn::Module& module, std::span<const std::uint8_t> bytes) {
  torch::serialize::InputArchive archive;
  open_archive(archive, bytes, "network parameters");
  std::vector<std::pair<torch::Tensor, torch::Tensor>> loaded;  // (destination, saved value)
  try {
    read_module_tensors(module, archive, "", loaded);
  } catch (const c10::Error& error) {
    throw Error("cannot load network parameters: " + torch_message(error));
  }
  // Everything matched: copy in place (not set_, which would swap storage under optimisers).
  torch::NoGradGuard no_grad;
  for (auto& [destination, value] : loaded) destination.copy_(value);
}

std::vector<std::uint8_t> save_optimizer_bytes(const torch::optim::Optimizer& optimizer) {
  torch::serialize::OutputArchive archive;
  optimizer.save(archive);
  return archive_bytes(archive);
}

torch::Device resolve_device(const std::string& device) {
  if (device == "cpu") return torch::kCPU;
  if (torch::cuda::is_available()) return torch::kCUDA;
  if (device == "auto") return torch::kCPU;
  throw Error("algo.device = \"cuda\": this libtorch build has no usable CUDA device (Debian's libtorch-dev is "
              "CPU-only: scripts/build_torch2.sh builds against a CUDA libtorch); use \"cpu\" or \"auto\"");
}

namespace {

// The key a libtorch optimizer files a parameter's state under: the TensorImpl's address as a
// string in libtorch 1.x, the address itself from 2.0 on.
auto optimizer_state_key(const torch::Tensor& parameter) {
#if TORCH_VERSION_MAJOR >= 2
  return static_cast<void*>(parameter.unsafeGetTensorImpl());
#else
  return c10::guts::to_string(parameter.unsafeGetTensorImpl());
#endif
}

}  // namespace

std::vector<AdamSlot> native_adam_slots(torch::optim::Adam& optimizer) {
  if (optimizer.param_groups().size() != 1) throw Error("native_adam_slots: one parameter group is supported");
  auto& group = optimizer.param_groups().front();
  const auto& options = static_cast<const torch::optim::AdamOptions&>(group.options());
  if (options.weight_decay() != 0.0 || options.amsgrad())
    throw Error("native Adam steps plain Adam (weight_decay = 0, amsgrad = false), the options every marl learner "
                "builds its optimiser with; this optimiser has weight_decay = " + std::to_string(options.weight_decay()) +
                ", amsgrad = " + (options.amsgrad() ? "true" : "false"));
  std::vector<AdamSlot> slots;
  for (torch::Tensor& parameter : group.params()) {
    if (!parameter.grad().defined()) continue;
    auto& entry = optimizer.state()[optimizer_state_key(parameter)];
    if (!entry) {
      auto state = std::make_unique<torch::optim::AdamParamState>();
      state->step(0);
      state->exp_avg(torch::zeros_like(parameter, torch::MemoryFormat::Preserve));
      state->exp_avg_sq(torch::zeros_like(parameter, torch::MemoryFormat::Preserve));
      entry = std::move(state);
    }
    auto& state = static_cast<torch::optim::AdamParamState&>(*entry);
    state.step(state.step() + 1);
    AdamSlot slot;
    slot.values = native_pointer(parameter, "parameters");
    slot.gradients = native_pointer(parameter.grad(), "gradients");
    slot.first_moment = native_pointer(state.exp_avg(), "Adam moments");
    slot.second_moment = native_pointer(state.exp_avg_sq(), "Adam moments");
    slot.size = parameter.numel();
    slot.member_size = parameter.dim() > 0 && parameter.size(0) > 0 ? parameter.numel() / parameter.size(0) : slot.size;
    slot.step = state.step();
    slots.push_back(slot);
  }
  return slots;
}

void native_adam_step(torch::optim::Adam& optimizer, const AdamHyperparameters& hyper) {
  for (const AdamSlot& slot : native_adam_slots(optimizer)) {
    const auto count = static_cast<std::size_t>(slot.size);
    adam_step(std::span<float>(slot.values, count), std::span<const float>(slot.gradients, count),
              std::span<float>(slot.first_moment, count), std::span<float>(slot.second_moment, count), slot.step, hyper);
  }
}

void load_optimizer_bytes(torch::optim::Optimizer& optimizer, std::span<const std::uint8_t> bytes) {
  torch::serialize::InputArchive archive;
  open_archive(archive, bytes, "optimizer state");
  try {
    optimizer.load(archive);
  } catch (const c10::Error& error) {
    throw Error("cannot load optimizer state: " + torch_message(error));
  }
  // torch matches saved state to parameters by position only; check that the moments fit.
  if (dynamic_cast<torch::optim::Adam*>(&optimizer) != nullptr) {
    for (const auto& group : optimizer.param_groups()) {
      for (const torch::Tensor& parameter : group.params()) {
        const auto found = optimizer.state().find(optimizer_state_key(parameter));
        if (found == optimizer.state().end()) continue;  // no step taken for this parameter yet
        const auto& state = static_cast<const torch::optim::AdamParamState&>(*found->second);
        if (!state.exp_avg().sizes().equals(parameter.sizes()))
          throw Error("cannot load optimizer state: a saved Adam moment has shape " +
                      shape_text(state.exp_avg().sizes()) + " but its parameter " + shape_text(parameter.sizes()));
      }
    }
  }
}

}  // namespace marl::nn
