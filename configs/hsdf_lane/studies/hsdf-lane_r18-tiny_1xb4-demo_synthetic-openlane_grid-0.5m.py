# Tests whether the CPU demo gains from the paper's 0.5 m BEV grid (200 x 48) over its 1.0 m one.
_base_ = ['../hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py']
bev_grid = {{_base_.file_bev_grid}}


def _on_grid(steps):
    return [dict(step, bev_grid=bev_grid) if 'bev_grid' in step else step for step in steps]


train_pipeline = _on_grid(_base_.train_pipeline)
test_pipeline = _on_grid(_base_.test_pipeline)
model = dict(bev_grid=bev_grid)
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = _on_grid(_base_.val_evaluator)
test_evaluator = val_evaluator
