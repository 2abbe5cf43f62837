# Tests whether the CPU demo gains from a 432 x 288 input (1.5x its 288 x 192) with 2D targets.
_base_ = ['../hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py']
input_size = (288, 432)
image_target_size = (72, 108)


def _resized(steps):
    sizes = dict(LaneResize=dict(size=input_size),
                 GenerateImageLaneTargets=dict(output_size=image_target_size))
    return [dict(step, **sizes.get(step['type'], {})) for step in steps]


train_pipeline = _resized(_base_.train_pipeline)
test_pipeline = _resized(_base_.test_pipeline)
model = dict(input_size=input_size, aux_head_2d=dict(output_size=image_target_size))
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
