# Fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh after
# general.yaml: `train lstm --init` from that run's model.pt, the same network, a 4x lower rate
# and a 5x stronger collision term, closed loop from the start. Measured (session 6,
# runs/general_v2e from general_v2c): held-out free rate 80.8% -> 85% in 3 of 6 epochs; the
# model card has the unseen figures.
name: general_finetune
extends: general.yaml
description: >
  general.yaml's network and data, fine-tuned: collision weight 1 -> 5, learning rate
  0.002 -> 0.0005 (cosine), no teacher forcing, 6 epochs.
lstm:
  epochs: 6
  learning_rate: 0.0005
  teacher_forcing_start: 0.0
  collision_weight: 5.0
