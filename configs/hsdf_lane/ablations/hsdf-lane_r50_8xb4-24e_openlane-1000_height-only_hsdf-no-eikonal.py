# HSDF formulation ablation, row "HSDF w/o L_eik" (height-map supervision only).
_base_ = ['./hsdf-lane_r50_8xb4-24e_openlane-1000_height-only_hsdf.py']
model = {{_base_.no_eikonal}}
