# OpenLane v1 lane3d_1000 with the HSDF-Lane/HeightLane height maps (heightmap_<split>/).
# Layout under data_root: images/, lane3d_1000/{training,validation,test}/, heightmap_training/,
# heightmap_validation/. Build info files once with
#   python tools/create_data.py openlane --root-path data/openlane --out-dir data/openlane
# to start in seconds instead of parsing every JSON: ann_file='auto' takes
# openlane_<version>_infos_<split>.pkl from the data root when it is there and parses the JSONs
# otherwise (the log says which); ann_file='' always parses, a path names an info file.
_base_ = ['../bev_geometry.py']
dataset_type = 'OpenLaneDataset'
data_root = 'data/openlane/'
version = 'lane3d_1000'
backend_args = None
scenario_lists = dict(
    up_down='lane3d_1000/test/1000_up_down.txt',
    curve='lane3d_1000/test/1000_curve.txt',
    extreme_weather='lane3d_1000/test/1000_extreme_weather.txt',
    night='lane3d_1000/test/1000_night.txt',
    intersection='lane3d_1000/test/1000_intersection.txt',
    merge_split='lane3d_1000/test/1000_merge_split.txt')
train_pipeline = [
    dict(type='LoadLaneImageFromFile', backend_args=backend_args),
    dict(type='LoadLaneHeightMap', bev_grid={{_base_.bev_grid}}, backend_args=backend_args),
    dict(type='LaneResize', size={{_base_.input_size}}),
    dict(type='LanePhotoMetricAug', motion_blur_prob=0.2, brightness_contrast_prob=0.5,
         color_jitter_prob=0.1),
    dict(type='GenerateBEVLaneTargets', bev_grid={{_base_.bev_grid}}, heatmap_sigma=2.0,
         heatmap_radius=6, min_lane_length=3.0),
    dict(type='GenerateImageLaneTargets', output_size={{_base_.image_target_size}},
         thickness=3),
    dict(type='PackLaneInputs')
]
test_pipeline = [
    dict(type='LoadLaneImageFromFile', backend_args=backend_args),
    dict(type='LoadLaneHeightMap', bev_grid={{_base_.bev_grid}}, backend_args=backend_args),
    dict(type='LaneResize', size={{_base_.input_size}}),
    dict(type='PackLaneInputs')
]
train_dataloader = dict(
    batch_size=4,
    num_workers=4,
    persistent_workers=True,
    sampler=dict(type='DefaultSampler', shuffle=True),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        version=version,
        split='training',
        ann_file='auto',
        bev_grid={{_base_.bev_grid}},
        pipeline=train_pipeline))
val_dataloader = dict(
    batch_size=4,
    num_workers=4,
    persistent_workers=True,
    drop_last=False,
    sampler=dict(type='DefaultSampler', shuffle=False),
    dataset=dict(
        type=dataset_type,
        data_root=data_root,
        version=version,
        split='validation',
        ann_file='auto',
        bev_grid={{_base_.bev_grid}},
        pipeline=test_pipeline,
        test_mode=True))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='OpenLaneMetric', mode='official', data_root=data_root,
         scenario_lists=scenario_lists),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
