# Maximum slope angle ablation, theta = 5 deg: the paper default, i.e. the OpenLane-300 config.
_base_ = ['../hsdf-lane_r50_8xb4-24e_openlane-300.py']
