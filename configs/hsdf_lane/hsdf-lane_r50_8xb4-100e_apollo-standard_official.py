# The official code's switches on Apollo-Sim "standard": loads the released
# hsdflane_apollo_standard.pth (docs/official_checkpoints.md). The network is the OpenLane base
# model's, the post-processing Apollo's (-1.7 / 6.0 / 15 pixels), 100 epochs, 4 images per GPU.
# The split is the authors' own (tools/create_data.py apollo --split-source authors writes
# authors_splits/), not Gen-LaneNet's: the released weights were trained on it.
_base_ = [
    './hsdf-lane_r50_8xb4-100e_apollo-standard.py',
    '../_base_/models/hsdf-lane_official-switches.py'
]
model = {{_base_.official_switches}}
param_scheduler = [
    dict(s, **_base_.official_cosine) if s['type'] == 'CosineAnnealingLR' else s
    for s in _base_.param_scheduler
]
train_dataloader = dict(dataset=dict(splits_dir='authors_splits'))
val_dataloader = dict(dataset=dict(splits_dir='authors_splits'))
test_dataloader = val_dataloader
