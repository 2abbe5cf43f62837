_base_ = ['./apollo-standard.py']
train_dataloader = dict(dataset=dict(split='illus_chg'))
val_dataloader = dict(dataset=dict(split='illus_chg'))
test_dataloader = val_dataloader
