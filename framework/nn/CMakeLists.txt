# Batched networks and torch helpers. nn.cc is the component's only torch translation unit
# (torch headers dominate compile time); the public headers threads.h and mlp_shape.h do not
# include torch, torch_modules.h does and is meant for torch-using code only.
marl_add_component(marl_nn TORCH SOURCES
  nn.cc)
