# Component ablation, row B: L_H only (no L_eik, no LSPE).
_base_ = ['./hsdf-lane_r50_8xb4-24e_openlane-300_abl-c.py']
model = {{_base_.no_eikonal}}
