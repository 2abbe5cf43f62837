# HSDF formulation ablation (supplement, full OpenLane, height-map supervision only), row
# "HSDF (Ours)": L_H + L_eik train the network, every lane loss has weight 0.
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-1000.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.height_supervision_only}}
