# Third fine-tuning stage of models/general (issue 6), run by scripts/train_general.sh as
# `general_finetune_paper_cw20.yaml:8`: from general_finetune_paper.yaml's weights, the
# collision term doubled again (10 -> 20) and the paper maps' pairs eight times over.
name: general_finetune_paper_cw20
extends: general_finetune_paper.yaml
description: >
  general_finetune_paper.yaml continued with collision weight 20, 4 epochs.
lstm:
  epochs: 4
  collision_weight: 20.0
