# Model overrides of the paper's ablation rows (docs/paper_experiments.md maps every row to its
# config). Experiment configs apply one with `model = {{_base_.<name>}}` (a variable, so it
# combines with any model base); configs that need two inherit a config that applies the first.
# no LSPE (component table rows A-C, LSPE table row A): no heatmap head, so no L_hm either.
# With the learned BEV queries nothing reads the rendered HSDF feature then (the HSDF branch acts
# through the heights only) and its refinement block gets no gradient: the experiment configs
# that apply it set find_unused_parameters = True for distributed training.
no_lspe = dict(heatmap_head=None, lspe=dict(semantic_encoding='none'))
# LSPE design table rows B and C
lspe_mlp = dict(lspe=dict(semantic_encoding='mlp'))
lspe_concat = dict(lspe=dict(semantic_encoding='concat'))
# without L_H = L_render + L_hsdf (component table row A keeps only the eikonal term)
no_height_loss = dict(view_transform=dict(loss_render=None, loss_field=None))
# without the height-directional eikonal regularisation L_eik
no_eikonal = dict(view_transform=dict(loss_eikonal=None))
# "trained with height map estimation supervision only" (the supplement's HSDF table): every
# lane loss gets weight 0 (the network is unchanged; only the geometry losses train it)
height_supervision_only = dict(
    heatmap_head=dict(loss_heatmap=dict(loss_weight=0.0)),
    lane_head=dict(
        loss_seg=dict(loss_weight=0.0),
        loss_embedding=dict(loss_weight=0.0),
        loss_offset=dict(loss_weight=0.0)),
    aux_head_2d=dict(loss_seg=dict(loss_weight=0.0), loss_embedding=dict(loss_weight=0.0)))
# The model bases' forms where the CPU demo config keeps its own: the paper's loss forms
# (supplement eqs. S1, S4, S5-S7: BCE without pos_weight, offset averaged over the lane cells,
# squared push/pull hinges averaged per image) and the learned BEV queries only.
# tools/analysis_tools/run_ablation.py applies it to every row before the row's overrides.
full_scale_forms = dict(
    transformer=dict(query_content='embedding'),
    lane_head=dict(
        loss_seg=dict(pos_weight=1.0),
        loss_embedding=dict(squared=True, reduction='image'),
        loss_offset=dict(normalize='lane_pixels')),
    aux_head_2d=dict(loss_seg=dict(pos_weight=1.0),
                     loss_embedding=dict(squared=True, reduction='image')))
