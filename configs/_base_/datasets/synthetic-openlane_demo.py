# Pipelines, loaders and evaluators of the CPU demo on the synthetic set (grid and sizes from
# synthetic-openlane_1m-grid.py). No photometric augmentation (the generator already varies
# weather, lighting and shadows), narrower heatmap Gaussians and 2D lines for the coarser maps,
# one loader worker each (2-core machines).
_base_ = ['./synthetic-openlane_1m-grid.py']
train_pipeline = [
    dict(type='LoadLaneImageFromFile'),
    dict(type='LoadLaneHeightMap', bev_grid={{_base_.bev_grid}},
         file_bev_grid={{_base_.file_bev_grid}}),
    dict(type='LaneResize', size={{_base_.input_size}}),
    dict(type='GenerateBEVLaneTargets', bev_grid={{_base_.bev_grid}}, heatmap_sigma=1.0,
         heatmap_radius=3, min_lane_length=3.0),
    dict(type='GenerateImageLaneTargets', output_size={{_base_.image_target_size}}, thickness=2),
    dict(type='PackLaneInputs')
]
test_pipeline = [
    dict(type='LoadLaneImageFromFile'),
    dict(type='LoadLaneHeightMap', bev_grid={{_base_.bev_grid}},
         file_bev_grid={{_base_.file_bev_grid}}),
    dict(type='LaneResize', size={{_base_.input_size}}),
    dict(type='PackLaneInputs')
]
train_dataloader = dict(batch_size=4, num_workers=1, persistent_workers=True,
                        dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(batch_size=4, num_workers=1, persistent_workers=True,
                      dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='OpenLaneMetric', mode='official', data_root={{_base_.data_root}},
         scenario_lists={{_base_.synthetic_scenario_lists}}),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
