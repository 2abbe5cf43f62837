# The official code's switches: loads and reproduces the released base checkpoint.
_base_ = [
    './hsdf-lane_r50_8xb4-24e_openlane-1000.py', '../_base_/models/hsdf-lane_official-switches.py'
]
model = {{_base_.official_switches}}
