# Component ablation, row A: the eikonal regularisation only (no L_H, no LSPE).
_base_ = ['./hsdf-lane_r50_8xb4-24e_openlane-300_abl-c.py']
model = {{_base_.no_height_loss}}
