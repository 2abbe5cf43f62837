# Component ablation, row D: the full model (L_eik + L_H + LSPE), i.e. the OpenLane-300 config.
_base_ = ['../hsdf-lane_r50_8xb4-24e_openlane-300.py']
