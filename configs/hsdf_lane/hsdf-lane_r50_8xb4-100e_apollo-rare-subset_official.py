# The official code's switches on Apollo-Sim "rare_subset" (authors' split: trained on the
# standard train set, validated on every frame of folders 06-11, so the two overlap). The
# authors released no rare_subset file: their hsdflane_apollo_standard.pth is evaluated here.
_base_ = [
    './hsdf-lane_r50_8xb4-100e_apollo-rare-subset.py',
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
