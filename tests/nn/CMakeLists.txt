# test_nn.cc includes torch itself, so it links marl_torch.
marl_add_test(marl_nn_tests SOURCES test_nn.cc LINK marl_torch)
