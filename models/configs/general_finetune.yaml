# Fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh after
# general.yaml: `train lstm --init` from that run's model.pt, the same network, a 4x lower rate
# and a 10x stronger collision term, closed loop from the start. Measured (session 6): unseen
# Cs -> Cg 71.4 -> 82.9% (paper generator), 55.9 -> 64.5% (varied); weight 5 instead of 10:
# 79.5%, 63.4%; models/general's card.
name: general_finetune
extends: general.yaml
description: >
  general.yaml's network and data, fine-tuned: collision weight 1 -> 10, learning rate
  0.002 -> 0.0005 (cosine), no teacher forcing, 6 epochs.
lstm:
  epochs: 6
  learning_rate: 0.0005
  teacher_forcing_start: 0.0
  collision_weight: 10.0
