# HSDF-Lane (paper switches) on the 300-segment OpenLane subset (ablations).
_base_ = [
    '../_base_/datasets/openlane-300.py', '../_base_/models/hsdf-lane_r50.py',
    '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py'
]
model = dict(bev_grid={{_base_.bev_grid}}, input_size={{_base_.input_size}},
             aux_head_2d=dict(output_size={{_base_.image_target_size}}))
