# A small HSDF-Lane for CPU training (the CPU demo): the architecture and losses of
# hsdf-lane_r50.py, scaled down. ResNet-18 at half width up to layer2 (stride 8, 64 channels), a
# small HSDF MLP, one transformer layer, a half-width BEV head without the x2 upsample, and a 2D
# auxiliary head that upsamples once. Grid, input size and 2D output size come from the
# experiment config, as for every model base.
_base_ = ['./hsdf-lane_r50.py']
embed_dims = 64
model = dict(
    # No ImageNet weights exist for a half-width ResNet-18: always trained from scratch.
    backbone=dict(depth=18, base_channels=32, num_stages=2, strides=(1, 2), dilations=(1, 1),
                  out_indices=(1, ), init_cfg=None),
    view_transform=dict(
        in_channels=embed_dims,
        field=dict(compress_channels=32, hidden_channels=32, last_hidden_channels=16)),
    heatmap_head=dict(in_channels=embed_dims, feat_channels=32),
    lspe=dict(embed_dims=embed_dims),
    transformer=dict(embed_dims=embed_dims, num_layers=1,
                     layer_cfg=dict(feedforward_channels=2 * embed_dims)),
    lane_head=dict(in_channels=embed_dims, upsample_first=False, channels=(32, 64)),
    aux_head_2d=dict(in_channels=embed_dims, upsample_scales=(2.0, 1.0)))
