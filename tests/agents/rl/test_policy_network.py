"""The fixed-order evaluation of the shipped policies: torch's scores, the same greedy actions,
and sums in the order the source writes them."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from agents import MODEL_AGENTS, make_agent
from agents.rl import policy_network
from agents.rl.policy_network import PolicyNetwork, dense

torch.set_num_threads(1)


def torch_scores(model, x: np.ndarray) -> np.ndarray:
    """The action scores stable-baselines3's predict ranks (Q-values, or the actor's logits)."""
    tensor = torch.as_tensor(x[None, :])
    with torch.no_grad():
        if hasattr(model.policy, "q_net"):
            return model.policy.q_net(tensor).numpy()[0]
        latent = model.policy.mlp_extractor.forward_actor(model.policy.extract_features(tensor))
        return model.policy.action_net(latent).numpy()[0]


@pytest.mark.parametrize("name", MODEL_AGENTS)
def test_scores_and_greedy_actions_are_torchs(name, env):
    agent = make_agent(name, env)
    rng = np.random.default_rng(0)
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        for _ in range(15):
            x = agent.model_input(obs)
            ours, theirs = agent.network.scores(x), torch_scores(agent.model, x)
            assert np.abs(ours - theirs).max() < 1e-4 * max(1.0, np.abs(theirs).max())
            mask = np.asarray(info["action_mask"], dtype=bool) if agent.masked else None
            predicted, _ = agent.model.predict(
                x, deterministic=True, **({"action_masks": mask} if agent.masked else {})
            )
            assert agent.network.action(x, mask) == int(predicted)
            obs, _, terminated, truncated, info = env.step(
                int(rng.choice(np.flatnonzero(info["action_mask"])))
            )
            if terminated or truncated:
                break


def test_a_layer_is_summed_in_its_written_order():
    rng = np.random.default_rng(1)
    for n_in in (1, 3, 4, 7, 60):
        x, weight, bias = rng.normal(size=n_in), rng.normal(size=(9, n_in)), rng.normal(size=9)
        for activation in (policy_network.LINEAR, policy_network.RELU, policy_network.TANH):
            compiled, plain = dense(x, weight, bias, activation), dense.py_func(x, weight, bias, activation)
            assert compiled.tobytes() == plain.tobytes()


def test_the_mask_is_honoured_and_ties_go_to_the_first():
    network = PolicyNetwork.__new__(PolicyNetwork)
    network.layers = [(np.zeros((5, 2)), np.array([1.0, 3.0, 3.0, 0.5, 2.0]), policy_network.LINEAR)]
    assert network.action(np.zeros(2)) == 1
    assert network.action(np.zeros(2), np.array([True, False, False, True, True])) == 4


def test_an_unknown_layer_is_named():
    with pytest.raises(ValueError, match="unsupported layer LayerNorm"):
        policy_network._layers([nn.Linear(3, 4), nn.LayerNorm(4)])
