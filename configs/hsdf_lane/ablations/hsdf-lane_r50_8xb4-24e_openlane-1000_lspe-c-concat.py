# LSPE design ablation, row C: the heatmap concatenated to p_geo (LSPE semantic_encoding).
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-1000.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.lspe_concat}}
