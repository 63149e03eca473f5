# Third fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh as
# `general_finetune_offset.yaml:3`: general_finetune_paper.yaml's data and rate, the network
# grown by the cell offset input of the local view (patch_offset: where in its cell the
# previous node lies; train lstm --init starts the new inputs' weights at zero, so the first
# step recalls what the stage before did). Motivation: every path of the stage before that
# still collides on paper map 1 (8 attempts) does so in its one-cell gap, where a node at the
# left edge of the gap sees the same cells as one at the right edge.
name: general_finetune_offset
extends: general_finetune_paper.yaml
description: >
  general_finetune_paper.yaml with the local view's cell offset input (patch_offset), the
  paper maps' pairs counted three times (the pipeline's :3), 6 epochs.
lstm:
  model:
    patch_offset: true
