# @package _global_
# Skip the Δ0 reading (canm/delta0 is then NaN, canm_level "skipped").
canm: null
