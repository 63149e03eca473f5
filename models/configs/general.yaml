# Recipe of models/general (issue 6): a model for maps it never saw and any start and goal.
# Run the whole pipeline with scripts/train_general.sh (maps -> dataset -> CAE -> LSTM ->
# evaluation -> models/general with its card). Built on improved.yaml; the additions are marked
# "general". STATUS: written and smoke-tested on a toy scale on the CPU; the full-size run is
# still to be made, so the numbers below (epochs, batch, learning rates) are a first plan. The
# lines marked "from models/paper" carry over what made the paper-protocol model (two
# hypotheses, 16 hinge samples per segment, epoch selection on more queries); not yet tried on
# the general data.
name: general
description: >
  improved.yaml plus: the varied map generator (3-12 obstacles of rectangles, L and T shapes,
  rotated bars and discs, 0.1-0.7 m) for the CAE images and the training maps; start and goal
  anywhere in free space (dataset --sampling anywhere, hundreds of maps, few pairs each);
  all 8 symmetries of the square as augmentation (dihedral; start, goal, path and map alike);
  larger batches on an accelerator when there is one (device auto).
cae:
  model:
    channels: [12, 6, 3]
    strides: [1, 3, 5]
    kernel_size: 5
    activation: relu
    output_activation: linear     # deviation (as improved.yaml)
    bias: false
    init_range: 0.1
  num_images: 20000               # general: more, varied images
  val_images: 500
  epochs: 60
  batch_size: 200
  learning_rate: 0.001
  seed: 0
  environment:
    preset: varied                # general: the varied generator
lstm:
  model:
    code_size: 108
    code_hidden: 120
    path_hidden: 120
    branch_activation: tanh
    hidden_size: 120
    num_layers: 2
    bias: true                    # deviation
    init_range: 0.1
    output_mode: residual         # deviation
    hypotheses: 2                 # from models/paper (Table 3 worst map 92.6 -> 96.0%)
  epochs: 60
  batch_size: 1000                # general: 8x the paths per epoch; larger batches
  learning_rate: 0.003
  lr_schedule: cosine             # deviation
  min_lr_factor: 0.02
  grad_clip: 1.0                  # deviation
  teacher_forcing_start: 0.5      # deviation: scheduled teacher forcing -> closed loop
  teacher_forcing_epochs: 15
  feedback_noise_std: 0.005       # deviation
  detach_feedback: false
  mirror_augment: false
  augment: dihedral               # general: all 8 symmetries (start and goal anywhere)
  finetune_encoder: false         # general option; try true (encoder_learning_rate) vs false
  encoder_learning_rate: 0.0001
  device: auto                    # cuda when available, else cpu
  collision_weight: 1.0           # deviation: collision-aware hinge term
  collision_margin: 0.02
  collision_samples: 16           # from models/paper (long segments: 8 could step over a wall)
  extra_goal_steps: 2             # deviation
  val_fraction: 0.05
  val_max_queries: 40             # general: hundreds of maps are validated every epoch
  val_cross_queries: 100          # from models/paper: select the epoch on more queries
  recall:
    goal_threshold: 0.05
    max_steps: 60                 # general: anywhere paths can cross the whole map
  seed: 0
