#!/usr/bin/env bash
# Validation at K = 14, 8, 2 and 1 with the K intentions chosen for coverage
# (`intent.cover_rank_k=19`) or ranked by probability (`=0`), three evaluation keys per dataset
# (KEYS="1" for one) -> results/selection/cover_rank/<d>_<on|off>_<key>.json
#   bash experiments/cover_rank.sh [DATA_ROOT] [datasets...]
KS=${KS:-"14 8 2 1"} OFF=intent.cover_rank_k=0 exec bash "$(dirname "$0")/rank_switch.sh" \
    cover_rank intent.cover_rank_k=19 "$@"
