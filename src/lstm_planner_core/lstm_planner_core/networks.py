"""The paper's two networks: the convolutional autoencoder (Table 1) and the path LSTM (Table 2).

Both networks work in the *network frame* only (see :mod:`lstm_planner_core.frames`): the CAE
takes float32 images ``[B, 100, 100]`` (rows = y with row 0 at the smallest y, 1 = blocked), and
the LSTM takes points in normalised coordinates ``[-1, 1]^2``. For the paper's maps the network
frame is the world frame itself.

CAE (Table 1). Three 5x5 convolutions with 12, 6 and 3 filters and strides 1, 3, 5, ReLU, no
bias, weights drawn from U[-0.1, 0.1): 100 -> 96 -> 31 -> 6, so the code is 3 x 6 x 6 = 108
values (flattened channel-major, as ``torch.flatten``). The decoder used for training mirrors
it with transposed convolutions 6 -> 31 -> 96 -> 100; the stride-5 and stride-3 layers need
``output_padding=1`` to land on 31 and 96 exactly. The paper's decoder uses ReLU throughout
(``output_activation="relu"``); a linear last layer reconstructs better (``"linear"``).

Path LSTM (Table 2, section 3.3). Interpretation used here, since the paper's text and table
leave the exact wiring open: the 108-d code and the 4-d path input ``[previous node, goal]``
each feed their own fully connected hidden layer (``code_hidden`` and ``path_hidden`` units,
activation ``branch_activation``); the two are concatenated and fed to ``num_layers`` stacked
LSTM layers of ``hidden_size`` units (paper: 2 x 120); an identity output layer gives the next
node (2). No bias anywhere, weights U[-0.1, 0.1]. Because the code branch has no recurrence,
its contribution to the first LSTM layer's gates is constant for a map; recall precomputes it
once per map (:mod:`lstm_planner_core.recall`).

Deviations from the paper are config options: ``bias``, ``output_mode="residual"`` (predict the
step from the previous node instead of the absolute node), ``hypotheses`` (K scored next-node
proposals, recall follows the best; trained winner-takes-all), ``patch_size`` (a local view:
the P x P cells of the map image around the previous node feed a third branch, so that the
network sees where the obstacle edges near it are, which the one 108-number code of the whole
map cannot say to the centimetre on a map it never saw; ``patch_offset`` adds where in its cell
the node lies), other activations, other sizes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, cast

import torch
from torch import nn

from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.validate import require_int

IMAGE_SIZE = 100
CODE_SIZE = 108
POINT_DIM = 2

_ACTIVATIONS = ("relu", "tanh", "sigmoid", "linear")
_OUTPUT_MODES = ("absolute", "residual", "cell")


class ConfigError(LstmPlannerError, ValueError):
    """Raised for a network configuration that cannot be built."""


def _activation(name: str) -> nn.Module:
    """The torch module of an activation name (one of ``_ACTIVATIONS``)."""
    if name == "relu":
        return nn.ReLU()
    if name == "tanh":
        return nn.Tanh()
    if name == "sigmoid":
        return nn.Sigmoid()
    if name == "linear":
        return nn.Identity()
    raise ConfigError(f"unknown activation {name!r}; use one of {_ACTIVATIONS}")


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ConfigError(f"{name} must be one of {choices}, got {value!r}")


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Build a frozen config dataclass from a plain dict, rejecting unknown keys.

    Tuples stored as lists (YAML, JSON) are converted back to tuples.

    Raises:
        ConfigError: unknown keys, or values the dataclass rejects.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__} needs a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"unknown {cls.__name__} keys: {unknown}; known: {sorted(names)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    try:
        return cls(**values)
    except TypeError as exc:
        raise ConfigError(f"bad {cls.__name__}: {exc}") from exc


@dataclass(frozen=True)
class CAEConfig:
    """The convolutional autoencoder's architecture (defaults: the paper's Table 1).

    Attributes:
        image_size: input image edge (cells); the code size follows from the layers.
        channels: filters per convolution layer (12, 6, 3).
        strides: stride per layer (1, 3, 5).
        kernel_size: square kernel edge (5).
        activation: hidden activation of encoder and decoder (ReLU).
        output_activation: the decoder's last layer: ``relu`` (paper), ``linear`` or
            ``sigmoid``.
        bias: whether layers have a bias (paper: no).
        init_range: weights start uniform in ``[-init_range, init_range)`` (0.1); 0 keeps
            torch's default initialisation.
    """

    image_size: int = IMAGE_SIZE
    channels: tuple[int, ...] = (12, 6, 3)
    strides: tuple[int, ...] = (1, 3, 5)
    kernel_size: int = 5
    activation: str = "relu"
    output_activation: str = "relu"
    bias: bool = False
    init_range: float = 0.1

    def __post_init__(self) -> None:
        if len(self.channels) != len(self.strides) or not self.channels:
            raise ConfigError("channels and strides need the same, non-zero length")
        if min(self.channels) < 1 or min(self.strides) < 1 or self.kernel_size < 1:
            raise ConfigError("channels, strides and kernel_size must be >= 1")
        _check_choice("activation", self.activation, _ACTIVATIONS)
        _check_choice("output_activation", self.output_activation, _ACTIVATIONS)
        if self.init_range < 0:
            raise ConfigError(f"init_range must be >= 0, got {self.init_range}")
        if self.feature_sizes[-1] < 1:
            raise ConfigError(f"image_size {self.image_size} is too small for these layers")

    @property
    def feature_sizes(self) -> tuple[int, ...]:
        """Spatial edge after each layer, input first: (100, 96, 31, 6) for the paper."""
        sizes = [self.image_size]
        for stride in self.strides:
            sizes.append((sizes[-1] - self.kernel_size) // stride + 1)
        return tuple(sizes)

    @property
    def code_size(self) -> int:
        """Length of the flattened code (108 for the paper)."""
        return self.channels[-1] * self.feature_sizes[-1] ** 2

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (lists for tuples) for checkpoints and YAML."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class PathLSTMConfig:
    """The path LSTM's architecture (defaults: the paper's Table 2 as read in this module).

    Attributes:
        code_size: length of the map code input (108).
        code_hidden: units of the code branch's hidden layer (120).
        path_hidden: units of the path branch's hidden layer for ``[prev node, goal]`` (120).
        branch_activation: activation of both branch layers (``tanh``).
        hidden_size: units per LSTM layer (120).
        num_layers: stacked LSTM layers above the branches (2).
        bias: whether layers have biases (paper: no).
        init_range: weights start uniform in ``[-init_range, init_range]`` (0.1); 0 keeps
            torch's default initialisation.
        output_mode: ``absolute`` (paper: the output is the next node), ``residual`` (the
            output is added to the previous node) or ``cell`` (added to the centre of the
            previous node's cell, :func:`cell_centres`; needs the local view): a node's error
            then does not carry into the next one within a cell, so noisy steps along a
            one-cell passage stay on its centre line instead of drifting off it. Training
            passes the gradient straight through the centre to the node.
        hypotheses: next-node hypotheses K the head proposes per step (1: the paper's single
            output). With K > 1 the head also scores them, recall follows the best-scored one,
            and training is winner-takes-all: where the expert's route could pass an obstacle
            on either side, one hypothesis can learn each side instead of their average.
        patch_size: edge P (cells, odd) of the local view: the P x P cells of the map image
            centred on the previous node's cell (:func:`local_patches`) feed a third branch
            of ``patch_hidden`` units into the first LSTM layer; 0 (the paper): no local view.
        patch_hidden: units of the local view's branch (64).
        patch_offset: the local view's branch also reads where in its cell the previous node
            lies (:func:`cell_offsets`: two more inputs). The patch alone does not say it: a
            node at the left edge of a one-cell passage sees the same cells as one at the right
            edge, so it cannot tell which way to keep inside it.
    """

    code_size: int = CODE_SIZE
    code_hidden: int = 120
    path_hidden: int = 120
    branch_activation: str = "tanh"
    hidden_size: int = 120
    num_layers: int = 2
    bias: bool = False
    init_range: float = 0.1
    output_mode: str = "absolute"
    hypotheses: int = 1
    patch_size: int = 0
    patch_hidden: int = 64
    patch_offset: bool = False

    def __post_init__(self) -> None:
        for name in ("code_size", "code_hidden", "path_hidden", "hidden_size", "num_layers",
                     "hypotheses", "patch_hidden"):
            require_int(getattr(self, name), name, ConfigError)
        if self.patch_size < 0 or (self.patch_size and self.patch_size % 2 == 0):
            raise ConfigError(f"patch_size must be 0 or odd, got {self.patch_size}")
        if self.patch_offset and not self.patch_size:
            raise ConfigError("patch_offset needs a local view (patch_size > 0)")
        if self.output_mode == "cell" and not self.patch_size:
            raise ConfigError("output_mode cell needs a local view (patch_size > 0): its cells "
                              "are the view's")
        _check_choice("branch_activation", self.branch_activation, _ACTIVATIONS)
        _check_choice("output_mode", self.output_mode, _OUTPUT_MODES)
        if self.init_range < 0:
            raise ConfigError(f"init_range must be >= 0, got {self.init_range}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for checkpoints and YAML."""
        return asdict(self)


def _init_uniform(module: nn.Module, init_range: float) -> None:
    """Draw every parameter of ``module`` from U[-init_range, init_range] (0: keep default)."""
    if init_range <= 0:
        return
    with torch.no_grad():
        for param in module.parameters():
            param.uniform_(-init_range, init_range)


class CAE(nn.Module):
    """Convolutional autoencoder: image ``[B, 100, 100]`` -> code ``[B, 108]`` -> image."""

    def __init__(self, config: CAEConfig = CAEConfig()) -> None:
        super().__init__()
        self.config = config
        act = config.activation
        k = config.kernel_size
        sizes = config.feature_sizes
        enc: list[nn.Module] = []
        in_ch = 1
        for out_ch, stride in zip(config.channels, config.strides):
            enc += [nn.Conv2d(in_ch, out_ch, k, stride=stride, bias=config.bias),
                    _activation(act)]
            in_ch = out_ch
        self.encoder = nn.Sequential(*enc)
        dec: list[nn.Module] = []
        chans = (1,) + tuple(config.channels)
        for layer in reversed(range(len(config.strides))):
            stride = config.strides[layer]
            size_in, size_out = sizes[layer + 1], sizes[layer]
            padding_out = size_out - ((size_in - 1) * stride + k)
            if not 0 <= padding_out < stride:
                raise ConfigError(f"cannot mirror layer {layer}: output_padding {padding_out}")
            dec.append(nn.ConvTranspose2d(chans[layer + 1], chans[layer], k, stride=stride,
                                          output_padding=padding_out, bias=config.bias))
            dec.append(_activation(act if layer > 0 else config.output_activation))
        self.decoder = nn.Sequential(*dec)
        _init_uniform(self, config.init_range)

    @property
    def code_shape(self) -> tuple[int, int, int]:
        """``(channels, rows, cols)`` of the unflattened code: (3, 6, 6)."""
        side = self.config.feature_sizes[-1]
        return (self.config.channels[-1], side, side)

    def _as_batch(self, images: torch.Tensor) -> torch.Tensor:
        size = self.config.image_size
        if images.dim() == 2:
            images = images.unsqueeze(0)
        if images.dim() == 3:
            images = images.unsqueeze(1)
        if images.dim() != 4 or images.shape[1:] != (1, size, size):
            raise ValueError(f"images must be [B, {size}, {size}], got {tuple(images.shape)}")
        return images

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """Codes float ``[B, 108]`` of images ``[B, 100, 100]`` (or one ``[100, 100]``)."""
        return torch.flatten(self.encoder(self._as_batch(images)), start_dim=1)

    def decode(self, codes: torch.Tensor) -> torch.Tensor:
        """Reconstructions ``[B, 100, 100]`` of codes ``[B, 108]``."""
        z = codes.reshape(codes.shape[0], *self.code_shape)
        return self.decoder(z).squeeze(1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """Reconstruct images ``[B, 100, 100]`` -> ``[B, 100, 100]``."""
        return self.decode(self.encode(images))


@dataclass
class LSTMState:
    """Recurrent state: per layer, hidden and cell tensors ``[B, hidden_size]``."""

    h: list[torch.Tensor]
    c: list[torch.Tensor]


class PathLSTM(nn.Module):
    """Recalls the next node ``[B, 2]`` from a map code and ``[previous node, goal]``.

    All points are in the normalised network frame.
    """

    def __init__(self, config: PathLSTMConfig = PathLSTMConfig()) -> None:
        super().__init__()
        self.config = config
        self.code_branch = nn.Linear(config.code_size, config.code_hidden, bias=config.bias)
        self.path_branch = nn.Linear(2 * POINT_DIM, config.path_hidden, bias=config.bias)
        self.branch_act = _activation(config.branch_activation)
        first_in = config.code_hidden + config.path_hidden
        if config.patch_size:
            self.patch_branch = nn.Linear(patch_inputs(config), config.patch_hidden,
                                          bias=config.bias)
            first_in += config.patch_hidden
        sizes = [first_in] + [config.hidden_size] * (config.num_layers - 1)
        self.cells = nn.ModuleList(
            nn.LSTMCell(size, config.hidden_size, bias=config.bias) for size in sizes)
        k = config.hypotheses
        # K points, then (with K > 1) K scores.
        self.head = nn.Linear(config.hidden_size, k * POINT_DIM + (k if k > 1 else 0),
                              bias=config.bias)
        _init_uniform(self, config.init_range)

    def code_features(self, codes: torch.Tensor) -> torch.Tensor:
        """The code branch's output ``[B, code_hidden]`` for codes ``[B, 108]``."""
        if codes.dim() != 2 or codes.shape[1] != self.config.code_size:
            raise ValueError(f"codes must be [B, {self.config.code_size}], "
                             f"got {tuple(codes.shape)}")
        return self.branch_act(self.code_branch(codes))

    def initial_state(self, batch: int, like: torch.Tensor) -> LSTMState:
        """Zero state for ``batch`` queries (dtype and device of ``like``)."""
        zeros = [like.new_zeros(batch, self.config.hidden_size) for _ in self.cells]
        return LSTMState(h=list(zeros), c=[z.clone() for z in zeros])

    def step(self, code_feat: torch.Tensor, prev: torch.Tensor, goal: torch.Tensor,
             state: LSTMState, images: torch.Tensor | None = None,
             image_index: torch.Tensor | None = None) -> tuple[torch.Tensor, LSTMState]:
        """One recall step.

        Args:
            code_feat: ``[B, code_hidden]`` from :meth:`code_features`.
            prev: ``[B, 2]`` previous node (the start at the first step).
            goal: ``[B, 2]`` goal.
            state: the state after the previous step.
            images, image_index: the map images of the local view (required when
                ``patch_size > 0``), as :func:`local_patches` takes them.

        Returns:
            The next node ``[B, 2]`` (the best-scored hypothesis) and the new state.
        """
        points, scores, state = self.step_hypotheses(code_feat, prev, goal, state, images,
                                                     image_index)
        return _pick(points, _best(scores)), state

    def step_hypotheses(self, code_feat: torch.Tensor, prev: torch.Tensor, goal: torch.Tensor,
                        state: LSTMState, images: torch.Tensor | None = None,
                        image_index: torch.Tensor | None = None
                        ) -> tuple[torch.Tensor, torch.Tensor | None, LSTMState]:
        """One step's hypotheses ``[B, K, 2]``, their scores ``[B, K]`` (None for K = 1) and
        the new state; arguments as :meth:`step`."""
        path_feat = self.branch_act(self.path_branch(torch.cat([prev, goal], dim=1)))
        x = torch.cat([code_feat, path_feat], dim=1)
        if self.config.patch_size:
            if images is None:
                raise ValueError(f"this network looks at the map around each node "
                                 f"(patch_size {self.config.patch_size}): give the images")
            patch = local_patches(images, prev, self.config.patch_size, image_index)
            if self.config.patch_offset:
                patch = torch.cat([patch, cell_offsets(prev, images.shape[-1]).to(patch.dtype)],
                                  dim=1)
            x = torch.cat([x, self.branch_act(self.patch_branch(patch))], dim=1)
        h_new, c_new = [], []
        for layer, cell in enumerate(self.cells):
            h, c = cell(x, (state.h[layer], state.c[layer]))
            h_new.append(h)
            c_new.append(c)
            x = h
        out = self.head(x)
        k = self.config.hypotheses
        points = out[:, :k * POINT_DIM].reshape(-1, k, POINT_DIM)
        scores = out[:, k * POINT_DIM:] if k > 1 else None
        if self.config.output_mode == "residual":
            points = prev[:, None] + points
        elif self.config.output_mode == "cell":
            # Straight through: the step starts at the cell's centre, and the gradient flows to
            # the previous node as in residual mode (the centre moves with the node, a cell at
            # a time), so training through the closed loop still sees how a node moves the
            # ones after it.
            # (Cell mode has a local view, so its images are given.)
            centre = cell_centres(prev, cast(torch.Tensor, images).shape[-1]).to(points.dtype)
            points = (prev + (centre - prev).detach())[:, None] + points
        return points, scores, LSTMState(h=h_new, c=c_new)

    def rollout(self, codes: torch.Tensor, starts: torch.Tensor, goals: torch.Tensor,
                steps: int, teacher: torch.Tensor | None = None,
                teacher_mask: torch.Tensor | None = None,
                feedback_noise: torch.Tensor | None = None,
                detach_feedback: bool = False, images: torch.Tensor | None = None,
                image_index: torch.Tensor | None = None) -> torch.Tensor:
        """Recall ``steps`` nodes per query, feeding each output back as the next input.

        Args:
            codes: ``[B, 108]`` map codes.
            starts: ``[B, 2]`` start points.
            goals: ``[B, 2]`` goal points.
            steps: number of nodes to recall.
            teacher: optional ``[B, steps, 2]`` true nodes; where ``teacher_mask[b, k]`` is
                true, the true node ``k`` replaces the recalled one as the input of step
                ``k + 1`` (scheduled teacher forcing).
            teacher_mask: bool ``[B, steps]``, required with ``teacher``.
            feedback_noise: optional ``[B, steps, 2]`` added to each fed-back node.
            detach_feedback: cut the gradient through the fed-back node (default: full BPTT
                through the closed loop, as the paper).
            images, image_index: the map images of the local view (required when
                ``patch_size > 0``), as :func:`local_patches` takes them.

        Returns:
            Recalled nodes ``[B, steps, 2]`` (the best-scored hypothesis of each step).
        """
        return self.rollout_hypotheses(codes, starts, goals, steps, teacher, teacher_mask,
                                       feedback_noise, detach_feedback, images=images,
                                       image_index=image_index)[0]

    def rollout_hypotheses(self, codes: torch.Tensor, starts: torch.Tensor,
                           goals: torch.Tensor, steps: int,
                           teacher: torch.Tensor | None = None,
                           teacher_mask: torch.Tensor | None = None,
                           feedback_noise: torch.Tensor | None = None,
                           detach_feedback: bool = False,
                           choose_by: torch.Tensor | None = None,
                           images: torch.Tensor | None = None,
                           image_index: torch.Tensor | None = None
                           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """:meth:`rollout` with every step's hypotheses.

        ``choose_by``: optional ``[B, steps, 2]`` targets; each step then follows the
        hypothesis nearest to its target (winner-takes-all training) instead of the
        best-scored one.

        Returns:
            The followed nodes ``[B, steps, 2]``, all hypotheses ``[B, steps, K, 2]`` and
            their scores ``[B, steps, K]`` (None for K = 1).
        """
        if (teacher is None) != (teacher_mask is None):
            raise ValueError("teacher and teacher_mask go together")
        code_feat = self.code_features(codes)
        state = self.initial_state(starts.shape[0], starts)
        prev = starts
        outs, all_points, all_scores = [], [], []
        for k in range(steps):
            points, scores, state = self.step_hypotheses(code_feat, prev, goals, state, images,
                                                         image_index)
            which: torch.Tensor | None
            if choose_by is not None:
                which = nearest_hypothesis(points, choose_by[:, k])
            else:
                which = _best(scores)
            out = _pick(points, which)
            outs.append(out)
            all_points.append(points)
            all_scores.append(scores)
            prev = out.detach() if detach_feedback else out
            if teacher is not None:
                prev = torch.where(cast(torch.Tensor, teacher_mask)[:, k:k + 1], teacher[:, k],
                                   prev)
            if feedback_noise is not None:
                prev = prev + feedback_noise[:, k]
        # Every step has scores or none has (the number of hypotheses is the model's).
        scores_out = (None if all_scores[0] is None
                      else torch.stack(cast(list[torch.Tensor], all_scores), dim=1))
        return torch.stack(outs, dim=1), torch.stack(all_points, dim=1), scores_out


def local_patches(images: torch.Tensor, points: torch.Tensor, size: int,
                  image_index: torch.Tensor | None = None) -> torch.Tensor:
    """The local view: the ``size x size`` cells of a map image around each point.

    The cell of a point ``(x, y)`` of the network frame is column ``floor((x + 1) * N / 2)``,
    row ``floor((y + 1) * N / 2)`` (computed in the points' dtype: the recall engines do the
    same float32 operations, so they see the same cells); the patch holds the cells at row and
    column offsets ``-size // 2 .. size // 2`` from it, row-major (y outer, x inner). Cells
    outside the image read 1 (blocked: the map's border is a wall). No gradient flows to the
    points (the cells are a step function of them).

    Args:
        images: float ``[M, N, N]`` map images (rows = y, 1 = blocked), C-contiguous (else
            every call copies them all to index them).
        points: ``[B, 2]`` network-frame points.
        size: patch edge P (odd).
        image_index: int64 ``[B]``, the image of each point; None: image ``b`` for point ``b``
            (M == B), or the one image for all (M == 1).

    Returns:
        ``[B, P * P]`` in the images' dtype.
    """
    b, n = points.shape[0], images.shape[-1]
    if images.dim() != 3 or images.shape[1] != n:
        raise ValueError(f"images must be [M, N, N], got {tuple(images.shape)}")
    if image_index is None:
        if images.shape[0] not in (1, b):
            raise ValueError(f"{images.shape[0]} images for {b} points need an image_index")
        image_index = torch.arange(b, device=points.device) if images.shape[0] == b > 1 \
            else torch.zeros(b, dtype=torch.long, device=points.device)
    half = size // 2
    cell = torch.floor(_in_cells(points, n)).long()                           # [B, 2]: x, y
    offsets = torch.arange(-half, half + 1, device=points.device)
    rows = (cell[:, 1, None, None] + offsets[None, :, None]).expand(b, size, size)
    cols = (cell[:, 0, None, None] + offsets[None, None, :]).expand(b, size, size)
    inside = (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
    flat = (image_index[:, None, None] * (n * n) + rows.clamp(0, n - 1) * n
            + cols.clamp(0, n - 1))
    values = images.reshape(-1)[flat.reshape(b, -1)]
    return torch.where(inside.reshape(b, -1), values, torch.ones_like(values))


def cell_offsets(points: torch.Tensor, n: int) -> torch.Tensor:
    """Where each point ``[B, 2]`` lies in its cell of an ``n x n`` image: ``(x, y)`` from the
    cell's centre, in cells, in ``[-0.5, 0.5)`` (the cell of :func:`local_patches`, computed
    with the same float operations in the points' dtype; the recall engines do the same). No
    gradient flows to the points (as the cells')."""
    scaled = _in_cells(points, n)
    return scaled - torch.floor(scaled) - 0.5


def cell_centres(points: torch.Tensor, n: int) -> torch.Tensor:
    """The centre ``[B, 2]`` (network frame) of each point's cell of :func:`local_patches`
    (``(floor((p + 1) * n / 2) + 0.5) * (2 / n) - 1``, the float operations the recall engines
    do). No gradient flows to the points."""
    return (torch.floor(_in_cells(points, n)) + 0.5) * (2.0 / n) - 1.0


def _in_cells(points: torch.Tensor, n: int) -> torch.Tensor:
    """Points ``[B, 2]`` in cells of an ``n x n`` image from its corner (detached)."""
    return (points.detach() + 1.0) * (n / 2.0)


def patch_inputs(config: PathLSTMConfig) -> int:
    """Inputs of the local view's branch: the ``P * P`` cells, and the node's cell offset
    (2) with ``patch_offset``; 0 without a local view."""
    if not config.patch_size:
        return 0
    return config.patch_size ** 2 + (2 if config.patch_offset else 0)


def carry_weights(state_dict: dict[str, torch.Tensor], old: PathLSTMConfig,
                  new: PathLSTMConfig) -> dict[str, torch.Tensor]:
    """Weights of an ``old`` network for a ``new`` one, to fine-tune from, where ``new`` only
    adds the cell offset input (``patch_offset`` off -> on: the new inputs' weights are zero,
    so it recalls what the old one did) and / or steps from the cell's centre
    (``output_mode`` residual -> cell: the same weights; each node moves by at most half a cell
    from where the old network put it).

    Raises:
        ConfigError: the networks differ otherwise.
    """
    same_otherwise = replace(new, patch_offset=old.patch_offset,
                             output_mode=old.output_mode) == old
    offset_ok = new.patch_offset == old.patch_offset or new.patch_offset
    mode_ok = new.output_mode == old.output_mode or (old.output_mode, new.output_mode) == (
        "residual", "cell")
    if not (same_otherwise and offset_ok and mode_ok):
        raise ConfigError(f"cannot start a {new.to_dict()} network from a {old.to_dict()} one: "
                          f"only adding patch_offset and output_mode residual -> cell are "
                          f"supported")
    carried = dict(state_dict)
    if new.patch_offset and not old.patch_offset:
        weight = state_dict["patch_branch.weight"]                          # [Hq, P * P]
        carried["patch_branch.weight"] = torch.cat(
            [weight, weight.new_zeros(weight.shape[0], 2)], dim=1)
    return carried


def nearest_hypothesis(points: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Index ``[B]`` of the hypothesis ``points [B, K, 2]`` nearest to ``target [B, 2]``."""
    return ((points - target[:, None]) ** 2).sum(-1).argmin(dim=1)


def _best(scores: torch.Tensor | None) -> torch.Tensor | None:
    """Index ``[B]`` of the best-scored hypothesis (None: there is only one)."""
    return None if scores is None else scores.argmax(dim=1)


def _pick(points: torch.Tensor, which: torch.Tensor | None) -> torch.Tensor:
    """``[B, 2]``: hypothesis ``which [B]`` of ``points [B, K, 2]`` (None: the only one)."""
    if which is None:
        return points[:, 0]
    return points[torch.arange(points.shape[0], device=points.device), which]


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))


def set_torch_threads(num_threads: int) -> None:
    """Use at most ``num_threads`` intra-op threads (>= 1); the machine's 2 cores are shared."""
    require_int(num_threads, "num_threads", ConfigError)
    torch.set_num_threads(int(num_threads))

