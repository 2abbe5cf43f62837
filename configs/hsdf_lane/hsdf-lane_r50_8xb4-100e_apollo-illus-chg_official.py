# The official code's switches on Apollo-Sim "illus_chg" (authors' split): loads the released
# hsdflane_apollo_illus_chg.pth (docs/official_checkpoints.md).
_base_ = [
    './hsdf-lane_r50_8xb4-100e_apollo-illus-chg.py',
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
