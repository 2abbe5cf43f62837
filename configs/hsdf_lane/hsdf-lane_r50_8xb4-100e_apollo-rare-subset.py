# Apollo-Sim rare_subset split (official Gen-LaneNet split files).
_base_ = ['./hsdf-lane_r50_8xb4-100e_apollo-standard.py']
train_dataloader = dict(dataset=dict(split='rare_subset'))
val_dataloader = dict(dataset=dict(split='rare_subset'))
test_dataloader = val_dataloader
