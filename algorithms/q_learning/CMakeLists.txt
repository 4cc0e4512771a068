# The Q-learning kit: what dqn, vdn and qmix share (README.md). Registers no algorithm.
marl_add_component(marl_kit_q_learning TORCH SOURCES native_q_networks.cc)
