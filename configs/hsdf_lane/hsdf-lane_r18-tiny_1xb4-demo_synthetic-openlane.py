# CPU demo (tools/run_demo.py): the small HSDF-Lane of hsdf-lane_r18-tiny.py trained from scratch
# on the synthetic OpenLane-format set, 1.0 m BEV grid and 288 x 192 input
# (synthetic-openlane_demo.py), 5 epochs on 2 CPU cores. Training choices for the short schedule:
# AdamW lr 4e-3, no dropout, BEV embedding loss weight 2, and post-processing with a higher
# segmentation threshold, larger minimum clusters and clustering seeded in the near rows. How
# these were chosen and what the demo reaches: docs/cpu_demo.md.
# Unlike the paper configs it trains from scratch (backbone init_cfg=None: no ImageNet weights
# exist for the half-width ResNet-18) and keeps its own loss forms, the official code's (BCE
# pos_weight 10, offset averaged over all cells, unsquared push/pull hinges averaged over the
# batch), and the rendered HSDF feature in the BEV queries (query_content='embedding+hsdf'; the
# model bases use the learned queries only), with which the demo figures were measured. The
# model bases' forms are the variable full_scale_forms of
# configs/_base_/ablations/hsdf-lane_ablation-switches.py, which the small-scale ablation runner
# applies (docs/paper_experiments.md).
_base_ = [
    '../_base_/datasets/synthetic-openlane_demo.py', '../_base_/models/hsdf-lane_r18-tiny.py',
    '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py'
]
model = dict(
    bev_grid={{_base_.bev_grid}},
    input_size={{_base_.input_size}},
    backbone=dict(init_cfg=None),
    transformer=dict(query_content='embedding+hsdf', layer_cfg=dict(attn_dropout=0.0)),
    lane_head=dict(dropout=0.0,
                   loss_seg=dict(pos_weight=10.0),
                   loss_embedding=dict(squared=False, reduction='batch', loss_weight=2.0),
                   loss_offset=dict(normalize='all_pixels')),
    aux_head_2d=dict(output_size={{_base_.image_target_size}}, dropout=0.0,
                     loss_seg=dict(pos_weight=10.0),
                     loss_embedding=dict(squared=False, reduction='batch')),
    post_processor=dict(seg_threshold=1.0, min_cluster_size=12, cluster_order='near_first'))

max_epochs = 5
optim_wrapper = dict(optimizer=dict(lr=4e-3))
param_scheduler = [
    dict(type='LinearLR', start_factor=1e-2, by_epoch=False, begin=0, end=100),
    dict(type='CosineAnnealingLR', by_epoch=True, begin=0, end=max_epochs, T_max=max_epochs,
         eta_min=0.0, convert_to_iter_based=True)
]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
env_cfg = dict(dist_cfg=dict(backend='gloo'))
# Figures of 4 validation frames (every 25th) after the last epoch, in
# <work_dir>/<timestamp>/vis_data/vis_image/ and TensorBoard (docs/inference_and_visualization.md).
default_hooks = dict(logger=dict(interval=20), checkpoint=dict(interval=max_epochs),
                     visualization=dict(draw=True, interval=25, max_frames=4,
                                        last_epoch_only=True))
