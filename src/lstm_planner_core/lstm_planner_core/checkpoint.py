"""Self-describing checkpoints of the CAE and the path LSTM, and the model a planner loads.

A checkpoint file is a ``torch.save`` dict of plain data and tensors only (loaded with
``weights_only=True``, so a file cannot run code)::

    format          "lstm-planner-checkpoint"
    format_version  FORMAT_VERSION
    kind            "cae" | "path_lstm"
    config          the network's config dict (the model is rebuilt from it)
    state_dict      the weights
    metrics         dict of final / best figures (free-form, plain data)
    data_manifest   hash of the training data's manifest ("" when not from a dataset)
    provenance      dict: command line, training config, versions, time
    cae             (path_lstm only) the CAE checkpoint dict the codes came from, so one LSTM
                    file is a complete recall model
    resume          optional training state (optimizer, epoch, history, RNG) for resuming

Files are written atomically (temporary file in the same directory, then ``os.replace``).
"""

from __future__ import annotations

import os
import pickle
import platform
import re
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from lstm_planner_core.errors import LstmPlannerError
from lstm_planner_core.networks import (
    CAE,
    CAEConfig,
    ConfigError,
    PathLSTM,
    PathLSTMConfig,
    config_from_dict,
)

FORMAT = "lstm-planner-checkpoint"
FORMAT_VERSION = 1
KIND_CAE = "cae"
KIND_LSTM = "path_lstm"
MODEL_FILE = "model.pt"
"""File name of the complete (CAE + LSTM) model inside a model directory."""


class CheckpointError(LstmPlannerError, ValueError):
    """Raised for a checkpoint that is missing, corrupt, of another kind or format version."""


@dataclass(frozen=True)
class Provenance:
    """Where a checkpoint came from.

    Attributes:
        command: the command line that trained it.
        train_config: the training configuration as a plain dict.
        created_unix_s: wall-clock time of writing.
        versions: torch / python / platform versions.
    """

    command: str = ""
    train_config: dict[str, Any] = field(default_factory=dict)
    created_unix_s: float = 0.0
    versions: dict[str, str] = field(default_factory=dict)

    @staticmethod
    def now(train_config: dict[str, Any] | None = None,
            command: str | None = None) -> "Provenance":
        """Provenance of a checkpoint written now by this process."""
        return Provenance(
            command=command if command is not None else " ".join(sys.argv),
            train_config=dict(train_config or {}),
            created_unix_s=time.time(),
            versions={"torch": str(torch.__version__),
                      "python": str(platform.python_version()),
                      "platform": str(platform.platform())})


@dataclass(frozen=True, eq=False)
class LoadedCAE:
    """A CAE checkpoint, loaded: the model in eval mode and its description."""

    model: CAE
    metrics: dict[str, Any]
    data_manifest: str
    provenance: Provenance
    raw: dict[str, Any]


@dataclass(frozen=True, eq=False)
class PathModel:
    """A complete recall model: the CAE that makes codes and the LSTM trained on them.

    Attributes:
        cae: encoder of map images (eval mode).
        lstm: the path network (eval mode).
        metrics: the LSTM checkpoint's metrics.
        data_manifest: hash of the LSTM's training data manifest.
        provenance: how the LSTM was trained.
        resume: training state stored with the checkpoint (empty when none).
    """

    cae: CAE
    lstm: PathLSTM
    metrics: dict[str, Any]
    data_manifest: str
    provenance: Provenance
    resume: dict[str, Any] = field(default_factory=dict)


def _provenance_dict(provenance: Provenance) -> dict[str, Any]:
    return {"command": provenance.command, "train_config": provenance.train_config,
            "created_unix_s": provenance.created_unix_s, "versions": provenance.versions}


def cae_checkpoint_dict(model: CAE, metrics: dict[str, Any] | None = None,
                        data_manifest: str = "",
                        provenance: Provenance | None = None,
                        resume: dict[str, Any] | None = None) -> dict[str, Any]:
    """The checkpoint dict of a CAE (weights copied to CPU)."""
    out = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": KIND_CAE,
           "config": model.config.to_dict(),
           "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
           "metrics": dict(metrics or {}), "data_manifest": data_manifest,
           "provenance": _provenance_dict(provenance or Provenance.now())}
    if resume:
        out["resume"] = resume
    return out


def lstm_checkpoint_dict(model: PathLSTM, cae: dict[str, Any],
                         metrics: dict[str, Any] | None = None, data_manifest: str = "",
                         provenance: Provenance | None = None,
                         resume: dict[str, Any] | None = None) -> dict[str, Any]:
    """The checkpoint dict of a path LSTM together with its CAE's checkpoint dict."""
    if cae.get("kind") != KIND_CAE:
        raise CheckpointError("the LSTM checkpoint needs the CAE checkpoint dict it used")
    cae = {k: v for k, v in cae.items() if k != "resume"}
    out = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": KIND_LSTM,
           "config": model.config.to_dict(),
           "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
           "metrics": dict(metrics or {}), "data_manifest": data_manifest,
           "provenance": _provenance_dict(provenance or Provenance.now()), "cae": cae}
    if resume:
        out["resume"] = resume
    return out


def save_checkpoint(data: dict[str, Any], path: str | Path) -> Path:
    """Write a checkpoint dict atomically to ``path`` (parent directories are created)."""
    _validate(data, str(path))
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(data, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu",
                    kind: str | None = None) -> dict[str, Any]:
    """Read and validate a checkpoint dict.

    Args:
        path: the file, or a model directory holding ``model.pt``.
        map_location: where tensors go (``"cpu"``, ``"cuda:0"``, ...).
        kind: the expected kind (``"cae"`` or ``"path_lstm"``), or None for any.

    Raises:
        CheckpointError: missing, unreadable, corrupt, another format, version or kind.
    """
    file = Path(path)
    if file.is_dir():
        file = file / MODEL_FILE
    if not file.is_file():
        raise CheckpointError(f"no checkpoint at {file}")
    try:
        data = _load_quietly(file, map_location)
    except Exception as exc:  # torch raises many types for a damaged file
        raise CheckpointError(f"{file} is not a checkpoint of this project (lstm-planner): "
                              f"{_load_failure_reason(exc)}; it was refused without running "
                              "anything in it. Use a model.pt written by `lstm-planner train`."
                              ) from exc
    _validate(data, str(file))
    if kind is not None and data["kind"] != kind:
        raise CheckpointError(f"{file} holds a {data['kind']!r} checkpoint, expected {kind!r}")
    return data


def _load_quietly(file: Path, map_location: str | torch.device = "cpu") -> Any:
    """``torch.load`` of plain data and tensors only (``weights_only``), without torch's
    warnings about the pickle protocols of foreign files."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return torch.load(file, map_location=map_location, weights_only=True)


def checkpoint_data(path: str | Path) -> Any:
    """The plain data a checkpoint (or a model directory's ``model.pt``) holds, read once with
    ``weights_only`` (nothing in it is run); None when it cannot be read."""
    file = Path(path)
    if file.is_dir():
        file = file / MODEL_FILE
    try:
        return _load_quietly(file)
    except Exception:  # torch raises many types for a file that is no checkpoint
        return None


def format_of(data: Any) -> str:
    """The ``format`` that checkpoint data (:func:`checkpoint_data`) names for itself; ""
    when it names none. The CAE + LSTM checkpoints name none; the scale-free network's name
    theirs."""
    found = data.get("format", "") if isinstance(data, dict) else ""
    return found if isinstance(found, str) else ""


def _load_failure_reason(exc: BaseException) -> str:
    """Why torch could not read a file, in one line of our own.

    torch's own text for a refused pickle advises re-running with ``weights_only=False``, which
    would run whatever code the file holds; it is never passed on.
    """
    if isinstance(exc, pickle.UnpicklingError):
        found = re.search(r"GLOBAL ([\w.]+)", str(exc))
        if found:
            return f"it holds a reference to Python code ({found.group(1)}), not just weights"
        return "its content is not the plain data and tensors a checkpoint holds"
    if isinstance(exc, EOFError):
        return "it is empty or truncated"
    if isinstance(exc, RuntimeError) and "zip" in str(exc).lower():
        return "it is not a torch archive (damaged or another format)"
    return f"it is not a torch checkpoint file ({type(exc).__name__})"


def _validate(data: Any, where: str) -> None:
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{where} is not an lstm-planner checkpoint (not a checkpoint of "
                              "this project: it lacks the format marker)")
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{where} has format version {version}; this code reads "
                              f"version {FORMAT_VERSION}")
    if data.get("kind") not in (KIND_CAE, KIND_LSTM):
        raise CheckpointError(f"{where} has unknown kind {data.get('kind')!r}")
    for key in ("config", "state_dict", "metrics", "provenance"):
        if not isinstance(data.get(key), dict):
            raise CheckpointError(f"{where} lacks its {key!r} entry")
    if data["kind"] == KIND_LSTM:
        _validate(data.get("cae"), f"{where} (embedded CAE)")


def _provenance(data: dict[str, Any]) -> Provenance:
    p = data.get("provenance", {})
    return Provenance(command=str(p.get("command", "")),
                      train_config=dict(p.get("train_config", {})),
                      created_unix_s=float(p.get("created_unix_s", 0.0)),
                      versions=dict(p.get("versions", {})))


def _build(cls_model: type, cls_config: type, data: dict[str, Any],
           map_location: str | torch.device) -> Any:
    try:
        config = config_from_dict(cls_config, data["config"])
        model = cls_model(config)
        model.load_state_dict(data["state_dict"])
    except (ConfigError, RuntimeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"checkpoint does not fit a {cls_model.__name__}: {exc}") from exc
    return model.to(map_location).eval()


def cae_from_dict(data: dict[str, Any],
                  map_location: str | torch.device = "cpu") -> LoadedCAE:
    """Rebuild a CAE from a validated checkpoint dict."""
    _validate(data, "CAE checkpoint")
    if data["kind"] != KIND_CAE:
        raise CheckpointError(f"expected a CAE checkpoint, got {data['kind']!r}")
    model = _build(CAE, CAEConfig, data, map_location)
    return LoadedCAE(model=model, metrics=dict(data["metrics"]),
                     data_manifest=str(data.get("data_manifest", "")),
                     provenance=_provenance(data), raw=data)


def load_cae(path: str | Path, map_location: str | torch.device = "cpu") -> LoadedCAE:
    """Load a CAE checkpoint file, or the CAE embedded in a path-LSTM checkpoint / model dir."""
    data = read_checkpoint(path, map_location)
    return cae_from_dict(data["cae"] if data["kind"] == KIND_LSTM else data, map_location)


def load_model(path: str | Path, map_location: str | torch.device = "cpu") -> PathModel:
    """Load a complete recall model from a path-LSTM checkpoint or a model directory.

    Raises:
        CheckpointError: see :func:`read_checkpoint`; also when the file is a bare CAE.
    """
    data = read_checkpoint(path, map_location, kind=KIND_LSTM)
    cae = cae_from_dict(data["cae"], map_location).model
    lstm = _build(PathLSTM, PathLSTMConfig, data, map_location)
    if lstm.config.code_size != cae.config.code_size:
        raise CheckpointError(f"LSTM expects {lstm.config.code_size}-d codes, the CAE makes "
                              f"{cae.config.code_size}")
    return PathModel(cae=cae, lstm=lstm, metrics=dict(data["metrics"]),
                     data_manifest=str(data.get("data_manifest", "")),
                     provenance=_provenance(data), resume=dict(data.get("resume", {})))
