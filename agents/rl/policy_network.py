"""A trained policy's greedy action, computed the same way on every machine.

torch evaluates a network with the kernels the CPU offers (MKL or oneDNN's matrix products, ATen's
vectorised activations), so the scores of the modes differ in their last bits from one processor
to the next, and where two modes score nearly alike the greedy choice can differ too. The
shipped agents therefore act through :class:`PolicyNetwork`: the same weights, each layer's sums
written out in a fixed order in float64 (numba), tanh from :mod:`hmdp_gym.elementary`, so a
seeded episode of an RL agent is the same everywhere. Sampling (``deterministic=False``) and
training stay with torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from hmdp_gym import elementary

LINEAR, RELU, TANH = 0, 1, 2
"""A layer's activation: none, max(0, x), tanh."""


@njit(cache=True)
def dense(x, weight, bias, activation):
    """``activation(weight @ x + bias)`` with every sum in one fixed order: four running sums over
    the inputs j = 0, 4, 8, ... / 1, 5, 9, ... / ..., then ``bias + ((s0 + s1) + (s2 + s3))``
    (four chains keep the processor busy where one would wait on each addition).

    :param x: ``(n_in,)``; ``weight``: ``(n_out, n_in)``; ``bias``: ``(n_out,)``
    """
    n_in = weight.shape[1]
    whole = n_in - n_in % 4
    out = np.empty(weight.shape[0])
    for i in range(weight.shape[0]):
        s0 = s1 = s2 = s3 = 0.0
        for j in range(0, whole, 4):
            s0 = s0 + weight[i, j] * x[j]
            s1 = s1 + weight[i, j + 1] * x[j + 1]
            s2 = s2 + weight[i, j + 2] * x[j + 2]
            s3 = s3 + weight[i, j + 3] * x[j + 3]
        for j in range(whole, n_in):  # the last n_in % 4 inputs, in the chain their j % 4 names
            if j % 4 == 0:
                s0 = s0 + weight[i, j] * x[j]
            elif j % 4 == 1:
                s1 = s1 + weight[i, j] * x[j]
            else:
                s2 = s2 + weight[i, j] * x[j]
        total = bias[i] + ((s0 + s1) + (s2 + s3))
        if activation == RELU:
            total = total if total > 0.0 else 0.0
        elif activation == TANH:
            total = elementary.tanh(total)
        out[i] = total
    return out


def _layers(modules: list[Any]) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """(weight, bias, activation) of a sequence of torch ``Linear`` layers each followed by an
    optional ``ReLU`` or ``Tanh``, weights as float64."""
    from torch import nn

    layers: list[tuple[np.ndarray, np.ndarray, int]] = []
    for module in modules:
        if isinstance(module, nn.Linear):
            weight = module.weight.detach().cpu().double().numpy().copy()
            bias = module.bias.detach().cpu().double().numpy().copy()
            layers.append((weight, bias, LINEAR))
        elif isinstance(module, (nn.ReLU, nn.Tanh)) and layers and layers[-1][2] == LINEAR:
            weight, bias, _ = layers[-1]
            layers[-1] = (weight, bias, RELU if isinstance(module, nn.ReLU) else TANH)
        else:
            raise ValueError(
                f"policy network: unsupported layer {type(module).__name__}; the fixed-order "
                "evaluation takes Linear layers, each followed by at most one ReLU or Tanh"
            )
    return layers


def _score_modules(model: Any) -> list[Any]:
    """The modules from a stable-baselines3 model's (flattened) input to its action scores:
    DQN's Q-network, or PPO's / MaskablePPO's actor and action head."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if hasattr(policy, "q_net"):  # DQN
        extractor, head = policy.q_net.features_extractor, list(policy.q_net.q_net)
    else:
        extractor = (
            policy.features_extractor if policy.share_features_extractor else policy.pi_features_extractor
        )
        head = [*policy.mlp_extractor.policy_net, policy.action_net]
    if not isinstance(extractor, FlattenExtractor):
        raise ValueError(
            f"policy network: unsupported features extractor {type(extractor).__name__}, expected Flatten"
        )
    return head


class PolicyNetwork:
    """The action scores of a stable-baselines3 MLP policy (Q-values or logits), in float64.

    :param model: a loaded DQN, PPO or MaskablePPO model with an MLP policy
    :raises ValueError: a layer the fixed-order evaluation does not know (named)
    """

    def __init__(self, model: Any) -> None:
        self.layers = _layers(_score_modules(model))

    def scores(self, x: np.ndarray) -> np.ndarray:
        """The action scores for one model input (the scaled observation, shape ``(n_in,)``)."""
        out = np.asarray(x, dtype=np.float64).ravel()
        for weight, bias, activation in self.layers:
            out = dense(out, weight, bias, activation)
        return out

    def action(self, x: np.ndarray, mask: np.ndarray | None = None) -> int:
        """The greedy action: the first highest score, among ``mask``'s actions if given (as
        stable-baselines3's ``predict(deterministic=True)`` and MaskablePPO's masking choose)."""
        scores = self.scores(x)
        if mask is not None and np.any(mask):
            scores = np.where(mask, scores, -np.inf)
        return int(np.argmax(scores))


def fixed_order_network(model: Any) -> PolicyNetwork | None:
    """The model's :class:`PolicyNetwork`, or None where its policy is not a stable-baselines3 MLP
    of Linear, ReLU and Tanh layers (its own ``predict`` then decides, with torch's kernels)."""
    try:
        return PolicyNetwork(model)
    except (AttributeError, ValueError):
        return None
