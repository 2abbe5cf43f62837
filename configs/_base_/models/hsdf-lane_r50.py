# HSDF-Lane base model (paper Sec. 3, supplement S1): ResNet-50 up to layer3 (C4, 1024 channels,
# stride 16), HSDF view transform, lane heatmap + LSPE, a 2-layer height-guided deformable
# transformer, the BEV lane head and the 2D auxiliary head (training only).
# Paper-faithful switches (docs/paper_vs_official.md): LSPE p_geo from the height map, heatmap not
# detached, no x0.2 gradient scale, cell-centre rows in post-processing. The BEV queries are the
# learned embedding only, as in the authors' code (the paper does not say that F_hsdf is the query
# content; query_content='embedding+hsdf' adds it). The *_official experiment configs flip the
# switches to reproduce the released checkpoints.
# Losses follow the supplement (eqs. S1-S13): BCE without pos_weight + IoU (S1-S3), offset BCE
# averaged over the lane cells (S4), squared push/pull hinges averaged per image (S5-S7; the paper
# gives no margins, the official hinge distances 1 and 10 are kept), weights 5/60/1, 2D 3/0.5,
# geometry 10 * (render + field + 0.1 eikonal), heatmap 5 * Gaussian focal. The official code's
# pos_weight 10, all-pixel offset averaging, unsquared hinges and batch-wide embedding averaging
# are in hsdf-lane_official-switches.py.
# The backbone starts from torchvision's ImageNet ResNet-50 (IMAGENET1K_V1, the weights the
# official code's resnet50(pretrained=True) loads), named by its URL so that no torchvision is
# needed: mmengine downloads it with torch.hub into $TORCH_HOME/hub/checkpoints/ (default
# ~/.cache/torch/hub/checkpoints/resnet50-0676ba61.pth) on the first init_weights() and reads
# it from there afterwards. Offline: put the file there, or
# --cfg-options model.backbone.init_cfg.checkpoint=/path/to/resnet50-0676ba61.pth, or
# model.backbone.init_cfg=None (from scratch); docs/paper_experiments.md.
# The grid, the input size and the 2D head's output size come from the experiment config
# (configs/_base_/bev_geometry.py).
_base_ = ['./hsdf-view-transform.py']
embed_dims = 1024
imagenet_resnet50 = 'https://download.pytorch.org/models/resnet50-0676ba61.pth'
model = dict(
    type='HSDFLane',
    data_preprocessor=dict(
        type='LaneDataPreprocessor', mean=[123.675, 116.28, 103.53], std=[58.395, 57.12, 57.375],
        bgr_to_rgb=True),
    backbone=dict(
        type='mmdet.ResNet',
        depth=50,
        num_stages=3,
        strides=(1, 2, 2),
        dilations=(1, 1, 1),
        out_indices=(2, ),
        frozen_stages=-1,
        norm_cfg=dict(type='BN', requires_grad=True),
        norm_eval=False,
        style='pytorch',
        init_cfg=dict(type='Pretrained', checkpoint=imagenet_resnet50)),
    hsdf_feature_level=0,
    view_transform={{_base_.view_transform}},
    heatmap_head=dict(
        type='LaneHeatmapHead',
        in_channels=embed_dims,
        feat_channels=256,
        grad_scale=1.0,
        loss_heatmap=dict(type='mmdet.GaussianFocalLoss', alpha=2.0, gamma=4.0,
                          loss_weight=5.0)),
    lspe=dict(type='LSPE', embed_dims=embed_dims, geo_encoding='height', detach_heatmap=False,
              semantic_encoding='vector'),
    transformer=dict(
        type='HeightGuidedTransformer',
        embed_dims=embed_dims,
        num_layers=2,
        projection_convention='paper',
        query_content='embedding',
        layer_cfg=dict(
            type='HeightGuidedTransformerLayer',
            feedforward_channels=embed_dims,
            num_levels=1,
            self_attn_heads=8,
            self_attn_points=8,
            cross_attn_heads=4,
            cross_attn_points=4,
            attn_dropout=0.1)),
    lane_head=dict(
        type='BEVLaneHead',
        in_channels=embed_dims,
        upsample_first=True,
        embedding_channels=2,
        loss_seg=dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=5.0),
        loss_embedding=dict(type='LanePushPullLoss', pull_margin=1.0, push_margin=10.0,
                            squared=True, reduction='image', loss_weight=1.0),
        loss_offset=dict(type='LaneOffsetLoss', normalize='lane_pixels', loss_weight=60.0)),
    aux_head_2d=dict(
        type='ImageLaneAuxHead',
        in_channels=embed_dims,
        loss_seg=dict(type='LaneSegLoss', pos_weight=1.0, loss_weight=3.0),
        loss_embedding=dict(type='LanePushPullLoss', pull_margin=1.0, push_margin=10.0,
                            squared=True, reduction='image', loss_weight=0.5)),
    post_processor=dict(
        type='LanePostProcessor',
        seg_threshold=-1.5,
        embedding_margin=6.5,
        min_cluster_size=10,
        row_coordinate='center'))
