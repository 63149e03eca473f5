# The paper's recipe (Tables 1 and 2, section 3.3), as exactly as the paper specifies it.
# Where the paper gives no number (epochs, learning rate, CAE image count, recall threshold),
# the value below is this project's choice and is marked "not in the paper".
name: paper
description: >
  CAE 100x100 -> conv 12/6/3, strides 1/3/5, 5x5, ReLU, no bias, U[-0.1, 0.1), MSE, Adam,
  batch 200; LSTM: 108-d code and 4-d [previous node, goal] each into its own 120-unit layer,
  2 LSTM layers of 120 units, identity output 2, no bias, U[-0.1, 0.1], MSE, Adam, batch 200,
  trained closed loop (each recalled node fed back) with BPTT.
cae:
  model:
    channels: [12, 6, 3]
    strides: [1, 3, 5]
    kernel_size: 5
    activation: relu
    output_activation: relu
    bias: false
    init_range: 0.1
  num_images: 5000        # not in the paper ("a large amount")
  val_images: 500         # not in the paper
  epochs: 60              # not in the paper ("sufficiently repeating")
  batch_size: 200
  learning_rate: 0.001    # not in the paper (Adam's default)
  seed: 0
lstm:
  model:
    code_size: 108
    code_hidden: 120
    path_hidden: 120
    branch_activation: tanh   # not in the paper
    hidden_size: 120
    num_layers: 2
    bias: false
    init_range: 0.1
    output_mode: absolute
  epochs: 300             # not in the paper ("a sufficient number of epochs")
  batch_size: 200
  learning_rate: 0.001    # not in the paper (Adam's default)
  lr_schedule: constant
  teacher_forcing_start: 0.0
  feedback_noise_std: 0.0
  detach_feedback: false
  mirror_augment: false
  collision_weight: 0.0
  extra_goal_steps: 0
  val_fraction: 0.05
  recall:
    goal_threshold: 0.05  # not in the paper ("a certain threshold")
    max_steps: 40
  seed: 0
