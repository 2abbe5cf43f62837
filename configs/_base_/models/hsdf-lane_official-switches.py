# The official code's behaviour where it differs from the plain configs (docs/paper_vs_official.md),
# needed to load the released checkpoints, reproduce their numbers and train as the authors did.
# Every *_official experiment config inherits this file next to its plain config and applies
# all of it (variables, so they combine with any model base, schedule and dataset):
#   model = {{_base_.official_switches}}      # {{_base_.official_fpn_switches}} for the FPN model
#   param_scheduler = [dict(s, **_base_.official_cosine) if s['type'] == 'CosineAnnealingLR'
#                      else s for s in _base_.param_scheduler]
#   val_evaluator = [dict(m, **_base_.official_openlane_metric) if m['type'] == 'OpenLaneMetric'
#                    else m for m in _base_.val_evaluator]
#   test_evaluator = val_evaluator
# (mmengine replaces lists instead of merging them; _base_ is the merged base config there).
# tests/test_configs/test_official_configs.py checks that every *_official config does.

# the model: architecture, geometry, loss forms, post-processing
official_switches = dict(
    view_transform=dict(
        sampler=dict(placement='fixed_spacing', projection_convention='official'),
        renderer=dict(learnable_tau=False),
        loss_eikonal=dict(reduction='pair_mean')),
    heatmap_head=dict(grad_scale=0.2),
    lane_head=dict(
        loss_seg=dict(pos_weight=10.0),
        loss_embedding=dict(squared=False, reduction='batch'),
        loss_offset=dict(normalize='all_pixels')),
    aux_head_2d=dict(loss_seg=dict(pos_weight=10.0),
                     loss_embedding=dict(squared=False, reduction='batch')),
    lspe=dict(geo_encoding='learned', detach_heatmap=True),
    transformer=dict(projection_convention='official', query_content='embedding'),
    post_processor=dict(row_coordinate='top_edge'))
# the FPN model (HSDF-Lane-dagger): the official FPN is plain nn.Conv2d layers with PyTorch's
# default initialisation, where mmdet's FPN is Xavier-initialised
official_fpn_switches = dict(
    official_switches, neck=dict(init_cfg=dict(type='TorchDefaultInit', layer='Conv2d')))
# the schedule: the cosine annealing steps once per epoch (T_max = the epochs), not per iteration
official_cosine = dict(convert_to_iter_based=False)
# the evaluation: the authors score OpenLane with their BEV-LaneDet variant of the kit (the
# paper's figures); the kit itself is one override away:
#   --cfg-options val_evaluator.0.mode=official test_evaluator.0.mode=official
official_openlane_metric = dict(mode='bevlanedet')
