# LSPE design ablation, row D: the paper's LSPE (M * v), i.e. the OpenLane-1000 config.
_base_ = ['../hsdf-lane_r50_8xb4-24e_openlane-1000.py']
