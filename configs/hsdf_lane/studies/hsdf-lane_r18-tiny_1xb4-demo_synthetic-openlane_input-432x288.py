# Study of docs/cpu_demo.md ("Diagnosis"): the CPU demo at a 432 x 288 network input (1.5x the
# demo's 288 x 192 per side) with 2D targets to match. Everything else is the demo config's;
# the resize, the 2D targets and the model take the sizes below (tests/test_configs/
# test_configs.py checks that they agree).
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
