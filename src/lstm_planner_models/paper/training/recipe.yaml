# /work/main/install/lstm_planner_core/lib/lstm_planner_core/lstm-planner train lstm --config runs/improved_v8b.yaml --data data/paper_v8 --cae runs/cae_improved/model.pt --out runs/paper_v8b --threads 1 --no-progress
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
    hypotheses: 2
  epochs: 80
  batch_size: 200
  learning_rate: 0.002
  lr_schedule: cosine
  min_lr_factor: 0.02
  grad_clip: 1.0
  teacher_forcing_start: 0.5
  teacher_forcing_epochs: 12
  feedback_noise_std: 0.005
  detach_feedback: false
  mirror_augment: true
  augment: none
  finetune_encoder: false
  encoder_learning_rate: 0.0001
  device: cpu
  collision_weight: 10.0
  collision_margin: 0.02
  collision_samples: 16
  score_weight: 0.01
  extra_goal_steps: 2
  val_fraction: 0.05
  val_max_queries: 300
  val_cross_queries: 2000
  blocking:
    occupied_threshold: 65
    unknown_is_obstacle: true
    robot_radius_m: 0.0
  recall:
    goal_threshold: 0.05
    max_steps: 40
    keep_final_node: false
    dtype: float32
    engine: auto
    threads: 1
  seed: 0
  num_threads: 1
  plot_every: 1
