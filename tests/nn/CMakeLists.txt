# test_nn.cc and test_entity_network.cc include torch themselves, so they link marl_torch; test_native_mlp.cc checks the
# torch-free MLP against libtorch.
marl_add_test(marl_nn_tests SOURCES test_nn.cc test_native_mlp.cc test_entity_network.cc LINK marl_torch)
