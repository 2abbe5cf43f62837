# Component ablation (paper Table "key components", OpenLane-300), row C: L_eik + L_H, no LSPE.
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-300.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.no_lspe}}
find_unused_parameters = True  # DDP: nothing reads the rendered HSDF feature without LSPE
