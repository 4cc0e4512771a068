"""The example learner (python/examples/dqn_matrix_game.py): a PyTorch Double DQN trained through
the bindings learns the climbing game's safe equilibrium (greedy return 5 or more; random -3.4)
on three fixed seeds, in a few seconds each."""

from __future__ import annotations

import importlib.util



def load_example(repo):
    spec = importlib.util.spec_from_file_location("dqn_matrix_game", repo / "python/examples/dqn_matrix_game.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_pytorch_dqn_learns_the_climbing_game_through_the_bindings(repo):
    import torch  # noqa: F401  (the user's own torch: in the test venv, Debian's python3-torch; missing, the test fails)

    example = load_example(repo)
    returns = [example.train_dqn(seed)[0] for seed in (1, 2, 3)]
    assert all(r >= 5.0 for r in returns), returns
    assert sum(returns) / 3 > -3.44 + 8.0, "well above uniformly random play"
