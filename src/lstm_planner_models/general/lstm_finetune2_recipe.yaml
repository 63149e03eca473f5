# /work/main/src/lstm_planner_core/lstm_planner_core/cli.py train lstm --config runs/general_v2h/recipe.yaml --data data/general_v2/dataset data/general_paper_maps/dataset data/general_paper_maps/dataset data/general_paper_maps/dataset --init runs/general_v2g/lstm/model.pt --out runs/general_v2h/lstm --threads 1 --no-progress
lstm:
  model:
    code_size: 108
    code_hidden: 120
    path_hidden: 120
    branch_activation: tanh
    hidden_size: 120
    num_layers: 2
    bias: true
    init_range: 0.1
    output_mode: residual
    hypotheses: 1
    patch_size: 25
    patch_hidden: 64
  epochs: 6
  batch_size: 200
  learning_rate: 0.0003
  lr_schedule: cosine
  min_lr_factor: 0.02
  grad_clip: 1.0
  teacher_forcing_start: 0.0
  teacher_forcing_epochs: 5
  feedback_noise_std: 0.005
  detach_feedback: false
  mirror_augment: false
  augment: none
  finetune_encoder: false
  encoder_learning_rate: 0.0001
  device: auto
  collision_weight: 10.0
  collision_margin: 0.02
  collision_samples: 4
  score_weight: 0.01
  extra_goal_steps: 2
  val_fraction: 0.05
  val_max_queries: 5
  val_cross_queries: 10
  blocking:
    occupied_threshold: 65
    unknown_is_obstacle: true
    robot_radius_m: 0.0
  recall:
    goal_threshold: 0.05
    max_steps: 60
    keep_final_node: true
    dtype: float32
    engine: auto
    threads: 1
  seed: 0
  num_threads: 1
  plot_every: 1
