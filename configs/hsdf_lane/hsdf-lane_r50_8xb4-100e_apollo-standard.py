# HSDF-Lane on Apollo-Sim (official Gen-LaneNet "standard" split), 100 epochs. Apollo training
# has no 3 m lane-length filter and the official post-processing threshold is -1.7 / 15 pixels.
_base_ = [
    '../_base_/datasets/apollo-standard.py', '../_base_/models/hsdf-lane_r50.py',
    '../_base_/schedules/adamw-cosine_100e.py', '../_base_/default_runtime.py'
]
model = dict(
    bev_grid={{_base_.bev_grid}},
    input_size={{_base_.input_size}},
    aux_head_2d=dict(output_size={{_base_.image_target_size}}),
    post_processor=dict(seg_threshold=-1.7, embedding_margin=6.0, min_cluster_size=15))
