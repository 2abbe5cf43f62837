# HSDF-Lane (paper switches), ResNet-50 C4, OpenLane lane3d_1000, 24 epochs, 8 GPUs x 4 images
# (global batch 32; see configs/_base_/schedules/adamw-cosine_24e.py for fewer GPUs).
_base_ = [
    '../_base_/datasets/openlane-1000.py', '../_base_/models/hsdf-lane_r50.py',
    '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py'
]
model = dict(bev_grid={{_base_.bev_grid}}, input_size={{_base_.input_size}},
             aux_head_2d=dict(output_size={{_base_.image_target_size}}))
