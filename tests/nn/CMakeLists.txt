# test_nn.cc includes torch itself, so it links marl_torch; test_native_mlp.cc checks the
# torch-free MLP against libtorch.
marl_add_test(marl_nn_tests SOURCES test_nn.cc test_native_mlp.cc LINK marl_torch)
