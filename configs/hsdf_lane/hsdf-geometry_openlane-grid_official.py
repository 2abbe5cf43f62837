# The geometry core with the official code's switches (released checkpoints), taken from the
# shared official switch base.
_base_ = [
    './hsdf-geometry_openlane-grid.py', '../_base_/models/hsdf-lane_official-switches.py'
]
view_transform = {{_base_.official_switches.view_transform}}
