# LSPE design ablation, row B: the heatmap encoded by a per-cell MLP (LSPE semantic_encoding).
_base_ = [
    '../hsdf-lane_r50_8xb4-24e_openlane-1000.py',
    '../../_base_/ablations/hsdf-lane_ablation-switches.py'
]
model = {{_base_.lspe_mlp}}
