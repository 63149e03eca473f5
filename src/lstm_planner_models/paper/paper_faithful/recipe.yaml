# /work/main/install/lstm_planner_core/lib/lstm_planner_core/lstm-planner train lstm --config models/configs/paper.yaml --data data/paper_rrt --cae runs/cae_improved/model.pt --out runs/paper_faithful --threads 1 --epochs 40 --no-progress
lstm:
  model:
    code_size: 108
    code_hidden: 120
    path_hidden: 120
    branch_activation: tanh
    hidden_size: 120
    num_layers: 2
    bias: false
    init_range: 0.1
    output_mode: absolute
  epochs: 40
  batch_size: 200
  learning_rate: 0.001
  lr_schedule: constant
  min_lr_factor: 0.05
  grad_clip: 0.0
  teacher_forcing_start: 0.0
  teacher_forcing_epochs: 0
  feedback_noise_std: 0.0
  detach_feedback: false
  mirror_augment: false
  collision_weight: 0.0
  collision_margin: 0.02
  collision_samples: 4
  extra_goal_steps: 0
  val_fraction: 0.05
  val_max_queries: 300
  blocking:
    occupied_threshold: 65
    unknown_is_obstacle: true
    robot_radius_m: 0.0
  recall:
    goal_threshold: 0.05
    max_steps: 40
    keep_final_node: true
    dtype: float32
  seed: 0
  num_threads: 1
  plot_every: 1
