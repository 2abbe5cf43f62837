# HSDF-Lane-dagger (FPN P3-P5, 4 transformer layers), paper switches, OpenLane lane3d_1000.
_base_ = [
    '../_base_/datasets/openlane-1000.py', '../_base_/models/hsdf-lane_r50-fpn.py',
    '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py'
]
model = dict(bev_grid={{_base_.bev_grid}}, input_size={{_base_.input_size}},
             aux_head_2d=dict(output_size={{_base_.image_target_size}}))
