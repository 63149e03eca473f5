# Recipe of models/general (issue 6): a model for maps it never saw and any start and goal.
# Run the whole pipeline with scripts/train_general.sh (maps -> dataset -> CAE -> LSTM ->
# evaluation -> models/general with its card). Built on improved.yaml; the additions are marked
# "general". The lever that matters on unseen maps is the local view (patch_size: the 25 x 25
# cells of the map around each node as an extra input; docs/experiments/local_patch.py
# measured unseen Cs -> Cg 14.9 -> 42.3% with a 15 x 15 one at a small scale; 25 beat 15 at full
# scale, see models/general's card). general_finetune.yaml continues from this run. Sized for
# the 2-core CPU (~1.5 h); with an accelerator, raise epochs, use augment: dihedral, more maps.
name: general
description: >
  improved.yaml plus: the varied map generator (3-12 obstacles of rectangles, L and T shapes,
  rotated bars and discs, 0.1-0.7 m) for the CAE images and the training maps; 1000 maps with
  100 pairs each, half Cs -> Cg and half anywhere in free space (dataset --sampling mixed),
  resampled to 32 nodes, plus Cs -> Cg pairs on the paper's 10 maps; a local view of the map
  around each node (patch_size 25).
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
    hypotheses: 1
    patch_size: 25                # general: the local view, 25 x 25 cells (0.5 m on 2 m maps)
    patch_hidden: 64
  epochs: 24
  batch_size: 200
  learning_rate: 0.002
  lr_schedule: cosine             # deviation
  min_lr_factor: 0.02
  grad_clip: 1.0                  # deviation
  teacher_forcing_start: 0.5      # deviation: scheduled teacher forcing -> closed loop
  teacher_forcing_epochs: 5
  feedback_noise_std: 0.005       # deviation
  detach_feedback: false
  mirror_augment: false
  augment: none                   # general: 1000 maps; dihedral multiplies an epoch by 8
  finetune_encoder: false         # general option; try true (encoder_learning_rate) vs false
  encoder_learning_rate: 0.0001
  device: auto                    # cuda when available, else cpu
  collision_weight: 1.0           # deviation: collision-aware hinge term
  collision_margin: 0.02
  collision_samples: 4            # 32 short segments per path
  extra_goal_steps: 2             # deviation
  val_fraction: 0.05
  val_max_queries: 5              # general: 1000 maps are validated every epoch
  val_cross_queries: 10
  recall:
    goal_threshold: 0.05
    max_steps: 60                 # general: anywhere paths can cross the whole map
  seed: 0
