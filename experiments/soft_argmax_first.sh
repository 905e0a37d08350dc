#!/usr/bin/env bash
# Validation at K = 8 and 2 with and without `intent.soft_argmax_first_k` (eq. 14's point kept
# first), the other intentions ranked by probability (`intent.cover_rank_k=0`: the coverage
# choice, which the shipped ETH-UCY and SDD models make below K = 20, would override it),
# three evaluation keys per dataset -> results/selection/soft_argmax_first/<d>_<on|off>_<key>.json
#   bash experiments/soft_argmax_first.sh [DATA_ROOT] [datasets...]
BASE=intent.cover_rank_k=0 exec bash "$(dirname "$0")/rank_switch.sh" soft_argmax_first \
    intent.soft_argmax_first_k=20 "$@"
