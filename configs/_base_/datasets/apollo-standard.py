# Apollo-Sim 3D lanes (Gen-LaneNet), official split files data_splits/<split>/{train,test}.json,
# height maps map/<folder>/<id>.npy. Images are 1920 x 1080 with a fixed K.
_base_ = ['./openlane-1000.py']
dataset_type = 'ApolloLaneDataset'
data_root = 'data/apollo/'
apollo_split = 'standard'
# The OpenLane pipeline without its 3 m lane-length filter (min_lane_length=0): neither the paper
# nor the official Apollo pipeline drops short lanes.
train_pipeline = [
    dict(type='LoadLaneImageFromFile', backend_args={{_base_.backend_args}}),
    dict(type='LoadLaneHeightMap', bev_grid={{_base_.bev_grid}},
         backend_args={{_base_.backend_args}}),
    dict(type='LaneResize', size={{_base_.input_size}}),
    dict(type='LanePhotoMetricAug', motion_blur_prob=0.2, brightness_contrast_prob=0.5,
         color_jitter_prob=0.1),
    dict(type='GenerateBEVLaneTargets', bev_grid={{_base_.bev_grid}}, heatmap_sigma=2.0,
         heatmap_radius=6, min_lane_length=0.0),
    dict(type='GenerateImageLaneTargets', output_size={{_base_.image_target_size}},
         thickness=3),
    dict(type='PackLaneInputs')
]
train_dataloader = dict(
    dataset=dict(_delete_=True, type=dataset_type, data_root=data_root, split=apollo_split,
                 subset='train', bev_grid={{_base_.bev_grid}},
                 pipeline=train_pipeline))
val_dataloader = dict(
    dataset=dict(_delete_=True, type=dataset_type, data_root=data_root, split=apollo_split,
                 subset='test', bev_grid={{_base_.bev_grid}},
                 pipeline={{_base_.test_pipeline}}, test_mode=True))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='ApolloLaneMetric'),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
