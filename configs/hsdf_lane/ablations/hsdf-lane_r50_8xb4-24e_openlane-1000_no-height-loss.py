# The full model without L_H (L_render + L_hsdf): only the eikonal term shapes the field.
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-1000.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.no_height_loss}}
