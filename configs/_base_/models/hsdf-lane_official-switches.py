# The official code's behaviour where it differs from the paper (docs/paper_vs_official.md),
# needed to load the released checkpoints and reproduce their numbers. Experiment configs apply
# it with `model = {{_base_.official_switches}}` (a variable, so it combines with any model base).
official_switches = dict(
    view_transform=dict(
        sampler=dict(placement='fixed_spacing', projection_convention='official'),
        renderer=dict(learnable_tau=False),
        loss_eikonal=dict(reduction='pair_mean')),
    heatmap_head=dict(grad_scale=0.2),
    lane_head=dict(
        loss_seg=dict(pos_weight=10.0),
        loss_embedding=dict(squared=False),
        loss_offset=dict(normalize='all_pixels')),
    aux_head_2d=dict(loss_seg=dict(pos_weight=10.0), loss_embedding=dict(squared=False)),
    lspe=dict(geo_encoding='learned', detach_heatmap=True),
    transformer=dict(projection_convention='official', query_content='embedding'),
    post_processor=dict(row_coordinate='top_edge'))
