# The CPU demo (hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py) trained with geometric
# augmentation: the training pipeline of ../_base_/datasets/synthetic-openlane_demo_geo-aug.py
# (flip, scale/crop, camera pitch/roll with exact camera updates; docs/data_preparation.md,
# "Geometric augmentation"). Everything else is the demo config's.
# mmengine refuses two bases that share keys, so this file cannot inherit both the demo config
# and that dataset base; it repeats the three transforms, and
# tests/test_configs/test_geo_aug_configs.py checks that both resolve to the same pipeline.
_base_ = ['./hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py']
geo_aug_transforms = [
    dict(type='LaneRandomFlip', bev_grid={{_base_.bev_grid}}, prob=0.5),
    dict(type='LaneRandomScaleCrop', scale_range=(0.9, 1.2), prob=0.5),
    dict(type='LaneRandomCameraRotation', max_pitch_deg=3.0, max_roll_deg=1.5, prob=0.5)
]
train_pipeline = [
    step for base_step in _base_.train_pipeline
    for step in (geo_aug_transforms + [base_step] if base_step['type'] == 'LaneResize' else
                 [base_step])
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
