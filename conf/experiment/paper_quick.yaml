# @package _global_
# The paper's grid in quick mode (short horizons, few epochs): a smoke test of the whole
# pipeline and the replication quick mode. Same as `experiment=paper quick=true`.
#   nlsysid-run -m experiment=paper_quick
defaults:
  - paper
  - _self_

quick: true
