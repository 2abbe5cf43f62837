# Apollo-Sim illus_chg split (official Gen-LaneNet split files).
_base_ = ['./hsdf-lane_r50_8xb4-100e_apollo-standard.py']
train_dataloader = dict(dataset=dict(split='illus_chg'))
val_dataloader = dict(dataset=dict(split='illus_chg'))
test_dataloader = val_dataloader
