"""An untrained, seeded tiny CAE + LSTM model directory.

Enough to run the planner node where no trained model is installed: the ``demo`` command falls
back to it (saying so), and the benchmark scripts and node tests use it because it loads in
milliseconds. Its recalled paths are poor; the planner's complete search makes the answers
valid.
"""

from __future__ import annotations

from pathlib import Path


def write_tiny_model(model_dir: Path, seed: int = 0) -> Path:
    """Save an untrained tiny CAE + LSTM as a model directory (``model_dir/model.pt``)."""
    import torch

    from lstm_planner_core.checkpoint import (
        MODEL_FILE,
        Provenance,
        cae_checkpoint_dict,
        lstm_checkpoint_dict,
        save_checkpoint,
    )
    from lstm_planner_core.networks import CAE, CAEConfig, PathLSTM, PathLSTMConfig

    torch.manual_seed(seed)
    cae = CAE(CAEConfig(channels=(2, 2, 3)))
    lstm = PathLSTM(PathLSTMConfig(code_size=cae.config.code_size, code_hidden=8,
                                   path_hidden=8, hidden_size=8, num_layers=1))
    # Plain strings only: the checkpoint is read back with weights_only=True.
    provenance = Provenance(command="lstm_planner_ros.tiny_model.write_tiny_model",
                            versions={"torch": str(torch.__version__)})
    cae_dict = cae_checkpoint_dict(cae, provenance=provenance)
    save_checkpoint(lstm_checkpoint_dict(lstm, cae_dict, provenance=provenance),
                    Path(model_dir) / MODEL_FILE)
    return Path(model_dir)
