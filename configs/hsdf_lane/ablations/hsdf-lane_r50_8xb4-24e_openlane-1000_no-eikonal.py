# The full model without the height-directional eikonal regularisation L_eik.
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-1000.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.no_eikonal}}
