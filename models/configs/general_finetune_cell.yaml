# Third fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh as
# `general_finetune_cell.yaml:3`: general_finetune_paper.yaml's data, each step taken from the
# centre of the previous node's cell instead of from the node (output_mode: cell; the weights
# carry over as they are, and training passes the gradient straight through the centre to the
# node), at a third of the rate, 3 epochs. Motivation: every path of the stage before that
# still collides on paper map 1 does so in its one-cell gap, drifting off the centre line node
# by node; anchored at the cell's centre, a node's error does not carry into the next.
# Measured (session 8, paper map 1, 2000 Cs -> Cg queries, one recall): the stage before 44.9%;
# the switch alone, untrained, 52.6%; this stage after one epoch 78.7%; the same stage
# without the straight-through gradient 17.0% after three (the closed loop's gradient stops at
# every centre). models/general's card has the rest.
name: general_finetune_cell
extends: general_finetune_paper.yaml
description: >
  general_finetune_paper.yaml with steps from the previous node's cell centre
  (output_mode: cell), learning rate 0.0001 (cosine), 3 epochs, the paper maps' pairs counted
  three times (the pipeline's :3).
lstm:
  model:
    output_mode: cell
  learning_rate: 0.0001
  epochs: 3
