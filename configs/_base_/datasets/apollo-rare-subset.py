_base_ = ['./apollo-standard.py']
train_dataloader = dict(dataset=dict(split='rare_subset'))
val_dataloader = dict(dataset=dict(split='rare_subset'))
test_dataloader = val_dataloader
