# The CPU demo's dataset base (synthetic-openlane_demo.py) with geometric augmentation in the
# training pipeline: horizontal flip, random scale/crop and a small camera pitch/roll, each with
# an exact update of K, ground2cam, lanes, labels and height map (docs/data_preparation.md,
# "Geometric augmentation"). They run on the file image after the height map is loaded and
# before LaneResize, so LaneResize records the augmented K as ori_intrinsic and the 2D targets
# follow the augmented image exactly. Validation and test pipelines are unchanged.
_base_ = ['./synthetic-openlane_demo.py']
geo_aug_transforms = [
    dict(type='LaneRandomFlip', bev_grid={{_base_.bev_grid}}, prob=0.5),
    dict(type='LaneRandomScaleCrop', scale_range=(0.9, 1.2), prob=0.5),
    dict(type='LaneRandomCameraRotation', max_pitch_deg=3.0, max_roll_deg=1.5, prob=0.5)
]
# mmengine replaces lists instead of merging them: the base's training pipeline with the
# transforms inserted before LaneResize (_base_ is the merged base config while this file runs).
train_pipeline = [
    step for base_step in _base_.train_pipeline
    for step in (geo_aug_transforms + [base_step] if base_step['type'] == 'LaneResize' else
                 [base_step])
]
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
