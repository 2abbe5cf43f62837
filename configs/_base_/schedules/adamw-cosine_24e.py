# The paper's schedule (supplement "Training Details"; docs/paper_vs_official.md "Schedule"): AdamW
# lr 5e-4, weight decay 1e-2, 1000-iteration linear warmup from ~0, then cosine annealing to 0
# over 24 epochs. The paper states neither the gradient clipping (35, the authors' code) nor how
# often the cosine steps: per iteration here, once per epoch in the authors' code and the
# *_official configs (official_cosine in configs/_base_/models/hsdf-lane_official-switches.py).
# Global batch 32: 8 GPUs x 4 images. With fewer GPUs keep 32 by accumulating gradients, e.g.
#   --cfg-options optim_wrapper.accumulative_counts=4      (2 GPUs x 4 images x 4 steps)
# or enable --auto-scale-lr to scale the lr to the real batch size instead.
max_epochs = 24
optim_wrapper = dict(
    type='OptimWrapper',
    optimizer=dict(type='AdamW', lr=5e-4, betas=(0.9, 0.999), eps=1e-8, weight_decay=1e-2),
    clip_grad=dict(max_norm=35, norm_type=2))
param_scheduler = [
    dict(type='LinearLR', start_factor=1e-3, by_epoch=False, begin=0, end=1000),
    dict(type='CosineAnnealingLR', by_epoch=True, begin=0, end=max_epochs, T_max=max_epochs,
         eta_min=0.0, convert_to_iter_based=True)
]
train_cfg = dict(type='EpochBasedTrainLoop', max_epochs=max_epochs, val_interval=max_epochs)
val_cfg = dict(type='ValLoop')
test_cfg = dict(type='TestLoop')
auto_scale_lr = dict(enable=False, base_batch_size=32)
