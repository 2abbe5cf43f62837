# HSDF-Lane with FPN (the paper's HSDF-Lane-dagger): ResNet-50 C3-C5 -> FPN P3-P5 at 256 channels;
# P3 feeds the HSDF sampling and the 2D head, all three levels feed a 4-layer transformer
# (see docs/paper_experiments.md). Same losses, initialisation and paper/official switches as
# hsdf-lane_r50.py (the FPN backbone runs all four ResNet stages of the same ImageNet ResNet-50).
# The FPN keeps mmdet's default (Xavier) init; the official FPN's PyTorch default init is
# official_fpn_switches in hsdf-lane_official-switches.py.
_base_ = ['./hsdf-lane_r50.py']
embed_dims = 256
model = dict(
    backbone=dict(num_stages=4, strides=(1, 2, 2, 2), dilations=(1, 1, 1, 1),
                  out_indices=(1, 2, 3)),
    neck=dict(type='mmdet.FPN', in_channels=[512, 1024, 2048], out_channels=embed_dims,
              num_outs=3),
    hsdf_feature_level=0,
    view_transform=dict(
        in_channels=embed_dims, field=dict(compress_channels=None, layer1_norm=True)),
    heatmap_head=dict(in_channels=embed_dims),
    lspe=dict(embed_dims=embed_dims),
    transformer=dict(
        embed_dims=embed_dims, num_layers=4,
        layer_cfg=dict(feedforward_channels=2 * embed_dims, num_levels=3)),
    lane_head=dict(in_channels=embed_dims),
    aux_head_2d=dict(in_channels=embed_dims),
    post_processor=dict(seg_threshold=-2.5, embedding_margin=6.0))
