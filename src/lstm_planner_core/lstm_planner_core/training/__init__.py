"""Training of the CAE and the path LSTM (the paper's phases 1 and 3), resumable and seeded.

CAE (``train_cae``): thousands of random environment images from the paper's generator (cheap,
cached in the output directory), MSE reconstruction, Adam, mini-batch 200.

LSTM (``train_lstm``): closed-loop training as the paper's section 3.3: each recalled node is
fed back as the next input, the squared node error is accumulated over the whole path and
back-propagated through time (BPTT), Adam, mini-batch 200. Options, all off in the paper's
recipe and each recorded in the checkpoint:

- scheduled teacher forcing: at epoch ``e`` each fed-back node is replaced by the true node with
  probability ``teacher_forcing_start * max(0, 1 - e / teacher_forcing_epochs)``, so training
  moves from teacher forcing to the pure closed loop of recall;
- ``feedback_noise_std``: Gaussian noise on the fed-back nodes (robustness to recall drift);
- ``mirror_augment``: every map and path also mirrored across the line y = -x in the network
  frame, ``(x, y) -> (-y, -x)``; this maps the paper's start region Cs and goal region Cg onto
  themselves, the image is transformed alike (``image[::-1, ::-1].T``) and re-encoded by the
  CAE, and a collision-free path stays collision-free (the grid maps onto itself cell by cell);
- ``augment``: ``none``, ``mirror_y_neg_x`` (the same as ``mirror_augment``) or ``dihedral``:
  every map and path also under all 7 other symmetries of the square (rotations by 90 degrees
  and mirrors, :mod:`lstm_planner_core.symmetry`), for data with start and goal anywhere;
- ``finetune_encoder``: the CAE's encoder is trained with the LSTM (its own learning rate
  ``encoder_learning_rate``); the codes are recomputed from the images for every batch and the
  fine-tuned CAE is the one embedded in the checkpoints (off: the CAE stays frozen, codes are
  computed once, as the paper);
- ``device``: ``cpu``, ``cuda``, ``cuda:N`` or ``auto`` for the LSTM (and encoder) training;
  validation recalls on the CPU as deployed; random draws are made on the CPU, so a run's
  draws do not depend on the device;
- ``collision_weight``: a collision-aware term, the hinge ``relu(margin - clearance)`` of points
  sampled along every recalled segment, clearance from a signed distance field of the map
  image, sampled bilinearly;
- ``lr_schedule: cosine`` and ``grad_clip``.

Every epoch is validated on held-out queries (a seeded split per map, never mirrored):
closed-loop node error (mean distance between recalled and expert nodes, network units) and the
collision-free rate of the recalled paths (recall as deployed, exact check on the full-resolution
map via :mod:`lstm_planner_core.collision`). A learning-curve CSV and PNG are rewritten every
epoch; ``last.pt`` holds the full resume state, ``model.pt`` the best model so far (the most
collision-free validation paths, then the lowest node error), loadable with
:func:`lstm_planner_core.checkpoint.load_model`.

Determinism: the weights are seeded with ``seed``; shuffling, teacher-forcing draws and noise
of epoch ``e`` come from a generator seeded with ``(seed, e)``, so a resumed run repeats the
uninterrupted one.

One module per concern: ``recipe`` (the configs and YAML recipes), ``runs`` (seeding, the
optimiser and its schedule, resume), ``curves`` (learning curves, progress bars), ``cae`` (CAE
training), ``lstm_data`` (the LSTM's tensors and held-out split), ``lstm_loop`` (the LSTM's
loss, validation and loop) and ``ddp`` (the loop under torch.distributed). Their public names
are importable from this package (``ddp``'s from :mod:`lstm_planner_core.training.ddp`).
"""

from lstm_planner_core.training.cae import CAE_IMAGE_SEED_BASE, cae_images, train_cae
from lstm_planner_core.training.curves import CURVE_CSV, CURVE_PNG, write_learning_curve
from lstm_planner_core.training.lstm_data import (
    LSTMData,
    MapSamplesLike,
    clearance_field,
    mirror_image,
    mirror_points,
    prepare_lstm_data,
)

# The collision term is private to the loop; tests and docs/experiments import it from here.
from lstm_planner_core.training.lstm_loop import (
    OneProcess,
    _collision_term as _collision_term,
    finetuned_cae_dict,
    lstm_loss,
    train_lstm,
    validate_lstm,
)
from lstm_planner_core.training.recipe import (
    CAETrainConfig,
    LSTMTrainConfig,
    TrainingRecipe,
    load_recipe,
    resolve_device,
    train_config_from_dict,
    train_config_to_dict,
)
from lstm_planner_core.training.runs import LAST_FILE, TrainResult

__all__ = ["CAETrainConfig", "LSTMTrainConfig", "TrainingRecipe", "TrainResult", "LSTMData",
           "load_recipe", "train_cae", "train_lstm", "prepare_lstm_data", "lstm_loss",
           "validate_lstm", "mirror_image", "mirror_points", "clearance_field", "cae_images",
           "finetuned_cae_dict", "resolve_device", "OneProcess",
           "train_config_from_dict", "train_config_to_dict", "write_learning_curve",
           "MapSamplesLike", "LAST_FILE", "CURVE_CSV", "CURVE_PNG", "CAE_IMAGE_SEED_BASE"]
