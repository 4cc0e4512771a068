// The translation unit of marl_torch_pch (cmake/MarlHelpers.cmake): it exists so that CMake
// precompiles <torch/torch.h> once, for every TORCH component to reuse. It defines nothing.
