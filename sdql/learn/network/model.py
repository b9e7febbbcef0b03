"""The Q-network: a multilayer perceptron with one head of action values per candidate T."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sdql.learn.network.torch_setup import torch


def q_network(n_obs: int, hidden: Sequence[int], n_heads: int, n_actions: int, seed: int) -> Any:
    """``n_obs`` inputs, ReLU layers of the ``hidden`` widths, ``n_heads × n_actions``
    outputs (head i: the action values at candidate T_i), initialised from ``seed``
    (PyTorch's default initialisation, drawn from a generator of its own)."""
    nn = torch().nn
    with torch().random.fork_rng(devices=[]):
        torch().manual_seed(seed)
        layers: list[Any] = []
        width = n_obs
        for size in hidden:
            layers += [nn.Linear(width, int(size)), nn.ReLU()]
            width = int(size)
        layers.append(nn.Linear(width, n_heads * n_actions))
        return nn.Sequential(*layers)


def parameters_as_arrays(module: Any, prefix: str) -> dict[str, np.ndarray]:
    """A module's parameters as arrays named ``prefix`` + their state-dict names."""
    return {
        f"{prefix}{name.replace('.', '_')}": tensor.detach().numpy().copy()
        for name, tensor in module.state_dict().items()
    }


def load_arrays(module: Any, arrays: dict[str, np.ndarray], prefix: str) -> None:
    """Parameters from what :func:`parameters_as_arrays` gave; ValueError on a shape
    that does not fit (a checkpoint of other hidden layers)."""
    state = module.state_dict()
    for name, tensor in state.items():
        key = f"{prefix}{name.replace('.', '_')}"
        if key not in arrays:
            raise ValueError(f"checkpoint lacks the network parameter {key}")
        if tuple(arrays[key].shape) != tuple(tensor.shape):
            raise ValueError(
                f"checkpoint network parameter {key} has shape {arrays[key].shape}, the "
                f"config gives {tuple(tensor.shape)}"
            )
        state[name] = torch().from_numpy(np.array(arrays[key], dtype=np.float32))
    module.load_state_dict(state)


def optimizer_as_arrays(optimizer: Any, prefix: str) -> dict[str, np.ndarray]:
    """Adam's moments and step count of every parameter, in parameter order."""
    out = {}
    params = [p for group in optimizer.param_groups for p in group["params"]]
    for i, p in enumerate(params):
        state = optimizer.state.get(p, {})
        for key in ("exp_avg", "exp_avg_sq", "step"):
            if key in state:
                out[f"{prefix}{i}_{key}"] = state[key].detach().numpy().copy()
    return out


def load_optimizer(optimizer: Any, arrays: dict[str, np.ndarray], prefix: str) -> None:
    """Adam's state from what :func:`optimizer_as_arrays` gave (none: a fresh optimiser)."""
    params = [p for group in optimizer.param_groups for p in group["params"]]
    for i, p in enumerate(params):
        keys = [f"{prefix}{i}_{key}" for key in ("exp_avg", "exp_avg_sq", "step")]
        if not all(k in arrays for k in keys):
            optimizer.state.pop(p, None)
            continue
        optimizer.state[p] = {
            "exp_avg": torch().from_numpy(np.array(arrays[keys[0]], dtype=np.float32)),
            "exp_avg_sq": torch().from_numpy(np.array(arrays[keys[1]], dtype=np.float32)),
            "step": torch().tensor(float(arrays[keys[2]]), dtype=torch().float32),
        }
