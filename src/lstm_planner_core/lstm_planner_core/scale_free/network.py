"""The scale-free recall network: a view-pyramid encoder and an LSTM that recalls node by node.

Per step the input is the node's views (:mod:`.views`, float32 ``[C, P, P]``: blocked share
and goal mark per pyramid level), the goal features (float32 ``[5]``) and the previous
displacement in step units (float32 ``[2]``); the output is the next displacement in step units,
float32 ``[2]`` of length at most 1 (one step of ``step_cells`` map cells; shorter steps only
next to the goal or a corner). The views are the map's own cells near the node and fixed
poolings of them farther out, so the same weights serve a 32-cell and a 1500-cell map.
"""

from __future__ import annotations

import torch
from torch import nn

from lstm_planner_core.scale_free.config import NetworkConfig, ScaleFreeError
from lstm_planner_core.scale_free.views import SCALAR_FEATURES

LSTMState = tuple[torch.Tensor, torch.Tensor]
"""(h, c), float32 ``[layers, B, hidden]`` each."""


def bound_unit(raw: torch.Tensor) -> torch.Tensor:
    """``raw`` ``[..., 2]`` scaled down to length <= 1 (vectors already shorter stay)."""
    norm = raw.norm(dim=-1, keepdim=True)
    return raw / torch.clamp(norm, min=1.0)


class ViewEncoder(nn.Module):
    """Views float32 ``[N, C, P, P]`` -> features float32 ``[N, feature_size]``."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        ch = config.conv_channels
        p = config.view_cells
        after = ((p + 1) // 2 + 1) // 2          # two stride-2 convolutions with padding 1
        self.layers = nn.Sequential(
            nn.Conv2d(config.view_channels, ch, 3, padding=1), nn.ReLU(),
            nn.Conv2d(ch, ch, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(ch, 2 * ch, 3, stride=2, padding=1), nn.ReLU(),
            nn.Flatten(),
            nn.Linear(2 * ch * after * after, config.feature_size), nn.ReLU())

    def forward(self, views: torch.Tensor) -> torch.Tensor:
        return self.layers(views)


class ScaleFreeRecallNet(nn.Module):
    """View encoder + LSTM + head; see the module docstring for the per-step contract."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = ViewEncoder(config)
        self.lstm = nn.LSTM(config.feature_size + SCALAR_FEATURES + 2, config.hidden_size,
                            num_layers=config.lstm_layers, batch_first=True)
        self.head = nn.Sequential(
            nn.Linear(config.hidden_size + SCALAR_FEATURES, 64), nn.ReLU(), nn.Linear(64, 2))

    def forward(self, views: torch.Tensor, scalars: torch.Tensor, previous: torch.Tensor,
                state: LSTMState | None = None) -> tuple[torch.Tensor, LSTMState]:
        """Displacements of a batch of sequences.

        Args:
            views: float32 ``[B, T, C, P, P]``.
            scalars: float32 ``[B, T, 5]`` goal features.
            previous: float32 ``[B, T, 2]`` previous displacement (step units; 0 at the start).
            state: the LSTM state to continue from (None: zeros).

        Returns:
            (displacements float32 ``[B, T, 2]``, length <= 1 in step units; the new state).
        """
        b, t = views.shape[:2]
        features = self.encoder(views.reshape(b * t, *views.shape[2:])).reshape(b, t, -1)
        out, new_state = self.lstm(torch.cat([features, scalars, previous], dim=-1), state)
        raw = self.head(torch.cat([out, scalars], dim=-1))
        return bound_unit(raw), new_state

    def step(self, views: torch.Tensor, scalars: torch.Tensor, previous: torch.Tensor,
             state: LSTMState | None) -> tuple[torch.Tensor, LSTMState]:
        """One recall step: views ``[B, C, P, P]``, scalars ``[B, 5]``, previous ``[B, 2]``
        -> (displacements float32 ``[B, 2]``, new state)."""
        out, new_state = self.forward(views[:, None], scalars[:, None], previous[:, None],
                                      state)
        return out[:, 0], new_state


def straight_to_aim_net(config: NetworkConfig) -> ScaleFreeRecallNet:
    """A network with hand-set weights whose every step is one full step straight for its aim
    (the goal, or the coarse route's portal): no learning at all. It is the baseline that says
    what the route and the action mask do alone; the head reads the aim's unit direction from
    the goal features and saturates it to a full step."""
    net = ScaleFreeRecallNet(config)
    h = config.hidden_size
    with torch.no_grad():
        for p in net.head.parameters():
            p.zero_()
        first, last = net.head[0], net.head[2]
        if not (isinstance(first, nn.Linear) and isinstance(last, nn.Linear)):
            raise ScaleFreeError("the head's first and last layers must be linear")
        for unit, (feature, sign) in enumerate(((0, 1), (0, -1), (1, 1), (1, -1))):
            first.weight[unit, h + feature] = sign
            last.weight[feature, unit] = 10.0 * sign
    return net.eval()
