# Third fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh as
# `general_finetune_cell.yaml:3`: general_finetune_paper.yaml's data and rate, each step taken
# from the centre of the previous node's cell instead of from the node (output_mode: cell; the
# same weights carry over). Motivation: every path of the stage before that still collides on
# paper map 1 does so in its one-cell gap, drifting off the centre line node by node; anchored
# at the cell's centre, a node's error does not carry into the next. The switch alone, before
# any training, took paper map 1 from 44.9 to 52.6% (one recall) and the unseen figures up by
# 0.1-0.3 points.
name: general_finetune_cell
extends: general_finetune_paper.yaml
description: >
  general_finetune_paper.yaml with steps from the previous node's cell centre
  (output_mode: cell), the paper maps' pairs counted three times (the pipeline's :3), 6 epochs.
lstm:
  model:
    output_mode: cell
