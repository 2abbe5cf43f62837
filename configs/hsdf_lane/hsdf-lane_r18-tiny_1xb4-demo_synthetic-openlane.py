# CPU demo (the README main job): a tiny HSDF-Lane trained from scratch on the synthetic
# OpenLane-format set in minutes on 2 cores. Same architecture and losses as the paper model,
# scaled down: ResNet-18 (half width) to layer2 (stride 8, 64 channels), a 288 x 192 input, a
# small HSDF MLP, one transformer layer, a half-width BEV head without the official x2 upsample,
# a 48 x 72 2D auxiliary head that upsamples once (not twice and back down), and a 1.0 m BEV
# grid over the paper's window (100 x 24 cells); the 0.5 m height maps on disk are
# block-averaged onto it by LoadLaneHeightMap.
# Short-schedule choices (5 epochs, ~1000 iterations): AdamW lr 4e-3 (official 5e-4; 4e-3 beat 2e-3
# on the training and the validation frames), no dropout, no photometric augmentation
# (the generator already varies weather, lighting and shadows), BEV embedding loss weight 2
# (official 1), and post-processing chosen on 100 *training* frames (logit >= 1.0, clusters of
# >= 12 cells, embedding clustering seeded in the near rows; the validation split was not used to
# choose them).
_base_ = [
    '../_base_/datasets/synthetic-openlane.py', '../_base_/models/hsdf-lane_r50.py',
    '../_base_/schedules/adamw-cosine_24e.py', '../_base_/default_runtime.py'
]
file_bev_grid = {{_base_.bev_grid}}
bev_grid = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=1.0)
input_size = (192, 288)
image_target_size = (48, 72)
channels = 64
model = dict(
    bev_grid=bev_grid,
    input_size=input_size,
    backbone=dict(depth=18, base_channels=32, num_stages=2, strides=(1, 2), dilations=(1, 1),
                  out_indices=(1, )),
    view_transform=dict(
        in_channels=channels,
        field=dict(compress_channels=32, hidden_channels=32, last_hidden_channels=16)),
    heatmap_head=dict(in_channels=channels, feat_channels=32),
    lspe=dict(embed_dims=channels),
    transformer=dict(embed_dims=channels, num_layers=1,
                     layer_cfg=dict(feedforward_channels=2 * channels, attn_dropout=0.0)),
    lane_head=dict(in_channels=channels, upsample_first=False, channels=(32, 64), dropout=0.0,
                   loss_embedding=dict(loss_weight=2.0)),
    aux_head_2d=dict(in_channels=channels, output_size=image_target_size,
                     upsample_scales=(2.0, 1.0), dropout=0.0),
    post_processor=dict(seg_threshold=1.0, min_cluster_size=12, cluster_order='near_first'))

train_pipeline = [
    dict(type='LoadLaneImageFromFile'),
    dict(type='LoadLaneHeightMap', bev_grid=bev_grid, file_bev_grid=file_bev_grid),
    dict(type='LaneResize', size=input_size),
    dict(type='GenerateBEVLaneTargets', bev_grid=bev_grid, heatmap_sigma=1.0, heatmap_radius=3,
         min_lane_length=3.0),
    dict(type='GenerateImageLaneTargets', output_size=image_target_size, thickness=2),
    dict(type='PackLaneInputs')
]
test_pipeline = [
    dict(type='LoadLaneImageFromFile'),
    dict(type='LoadLaneHeightMap', bev_grid=bev_grid, file_bev_grid=file_bev_grid),
    dict(type='LaneResize', size=input_size),
    dict(type='PackLaneInputs')
]
train_dataloader = dict(batch_size=4, num_workers=1, persistent_workers=True,
                        dataset=dict(pipeline=train_pipeline))
val_dataloader = dict(batch_size=4, num_workers=1, persistent_workers=True,
                      dataset=dict(pipeline=test_pipeline))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='OpenLaneMetric', mode='official', data_root={{_base_.data_root}},
         scenario_lists={{_base_.synthetic_scenario_lists}}),
    dict(type='HeightMapMetric', bev_grid=bev_grid)
]
test_evaluator = val_evaluator

max_epochs = 5
optim_wrapper = dict(optimizer=dict(lr=4e-3))
param_scheduler = [
    dict(type='LinearLR', start_factor=1e-2, by_epoch=False, begin=0, end=100),
    dict(type='CosineAnnealingLR', by_epoch=True, begin=0, end=max_epochs, T_max=max_epochs,
         eta_min=0.0, convert_to_iter_based=True)
]
train_cfg = dict(max_epochs=max_epochs, val_interval=1)
env_cfg = dict(dist_cfg=dict(backend='gloo'))
default_hooks = dict(logger=dict(interval=20), checkpoint=dict(interval=max_epochs))
