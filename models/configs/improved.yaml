# The project's improved recipe. Every deviation from paper.yaml is listed here and in the
# model card. STATUS: these settings were chosen from small CPU experiments on toy data
# (see test/test_training.py), then compared at full size against paper.yaml (model card).
name: improved
description: >
  Deviations from the paper: CAE linear last layer; LSTM biases, residual output (next node =
  previous node + output), 2 extra training steps past the goal with the goal as target
  (recall homes in and stops), scheduled teacher forcing 0.5 -> 0 over the first 12 epochs
  then pure closed loop, feedback noise, mirror augmentation across y = -x, collision-aware
  hinge loss, cosine learning-rate schedule, gradient clipping, a two-hypothesis output trained
  winner-takes-all (recall follows the best-scored hypothesis).
cae:
  model:
    channels: [12, 6, 3]
    strides: [1, 3, 5]
    kernel_size: 5
    activation: relu
    output_activation: linear     # deviation: reconstructs better than a bias-free ReLU/sigmoid
    bias: false
    init_range: 0.1
  num_images: 8000
  val_images: 500
  epochs: 60
  batch_size: 200
  learning_rate: 0.001
  seed: 0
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
    hypotheses: 2                 # deviation: two next-node hypotheses, winner-takes-all
  epochs: 80
  batch_size: 200
  learning_rate: 0.002
  lr_schedule: cosine             # deviation
  min_lr_factor: 0.02
  grad_clip: 1.0                  # deviation
  teacher_forcing_start: 0.5      # deviation: scheduled teacher forcing -> closed loop
  teacher_forcing_epochs: 12
  feedback_noise_std: 0.005       # deviation
  detach_feedback: false
  mirror_augment: true            # deviation: y = -x mirror keeps Cs and Cg in place
  collision_weight: 10.0          # deviation: collision-aware hinge (12 nodes, map 1: weight
                                  # 1 -> 3 -> 5 gave 99.1, 99.5, 99.6%; 8 nodes: 5 -> 8 -> 10
                                  # gave 98.1, 99.9 (worst map 99.5), 99.96% (worst 99.8))
  collision_margin: 0.02
  collision_samples: 16           # per segment: 8-node paths have long segments
  extra_goal_steps: 2             # deviation
  val_fraction: 0.05
  val_cross_queries: 2000         # the free rate of model selection on ~2200 queries per map
  recall:
    goal_threshold: 0.05
    max_steps: 40
    keep_final_node: false        # the node within the threshold is replaced by the goal
  seed: 0
