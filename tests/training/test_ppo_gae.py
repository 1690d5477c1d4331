"""GAE with failure terminations and time-out bootstrapping, against hand-computed numbers."""

from __future__ import annotations

from gaitnet_training.ppo import compute_gae
import pytest
import torch


def test_gae_matches_a_hand_computed_case_with_a_time_out() -> None:
    # One robot, 3 steps; step 1 is a time-out whose terminal observation has V = 4.
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    dones = torch.tensor([[False], [True], [False]])
    bootstrap = torch.tensor([[0.0], [4.0], [0.0]])
    gamma, lam = 0.9, 0.8
    adv, ret = compute_gae(rewards, values, dones, torch.tensor([2.0]), gamma, lam, bootstrap)
    # t=2: 3 + 0.9 * 2.0 - 1.5 = 3.3
    # t=1: (2 + 0.9 * 4) - 1.0 = 4.6, the trace is cut at the episode end
    # t=0: 1 + 0.9 * 1.0 - 0.5 = 1.4, plus 0.9 * 0.8 * 4.6 = 4.712
    assert adv[:, 0].tolist() == pytest.approx([4.712, 4.6, 3.3])
    assert ret[:, 0].tolist() == pytest.approx([5.212, 5.6, 4.8])


def test_failure_gets_no_bootstrap_and_columns_are_independent() -> None:
    rewards = torch.tensor([[1.0, 1.0], [-8.0, 1.0]])
    values = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    dones = torch.tensor([[False, False], [True, False]])
    adv, _ = compute_gae(rewards, values, dones, torch.tensor([10.0, 10.0]), 0.5, 1.0)
    # Robot 0 fails at t=1: A1 = -8, A0 = 1 + 0.5 * 0 + 0.5 * -8 = -3.
    # Robot 1 continues: A1 = 1 + 0.5 * 10 = 6, A0 = 1 + 0.5 * 6 = 4 (lam = 1: returns).
    assert adv[:, 0].tolist() == pytest.approx([-3.0, -8.0])
    assert adv[:, 1].tolist() == pytest.approx([4.0, 6.0])


def test_lambda_zero_is_the_one_step_td_error() -> None:
    rewards = torch.tensor([[1.0], [1.0]])
    values = torch.tensor([[2.0], [3.0]])
    dones = torch.zeros(2, 1, dtype=torch.bool)
    adv, _ = compute_gae(rewards, values, dones, torch.tensor([5.0]), 0.9, 0.0)
    assert adv[:, 0].tolist() == pytest.approx([1 + 0.9 * 3 - 2, 1 + 0.9 * 5 - 3])
