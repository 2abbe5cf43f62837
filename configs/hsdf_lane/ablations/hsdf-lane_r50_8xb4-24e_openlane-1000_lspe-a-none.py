# LSPE design ablation (supplement, full OpenLane), row A: no LSPE (no heatmap head, no L_hm).
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-1000.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.no_lspe}}
find_unused_parameters = True  # DDP: nothing reads the rendered HSDF feature without LSPE
