# Second fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh as
# `general_finetune_paper.yaml:3`: from general_finetune.yaml's weights, the paper's 10 maps'
# pairs three times over in the data (their one-cell gaps and tight corridors are rare on the
# varied maps), a lower rate. Measured (session 7, runs/general_v2h): paper map 1 8.9 -> 44.9%,
# the paper maps 90.8 -> 94.4%, unseen Cs -> Cg (paper generator) 82.9 -> 83.2%.
name: general_finetune_paper
extends: general_finetune.yaml
description: >
  general_finetune.yaml continued with the paper maps' pairs counted three times (the pipeline's
  :3), learning rate 0.0003 (cosine), 6 epochs.
lstm:
  learning_rate: 0.0003
