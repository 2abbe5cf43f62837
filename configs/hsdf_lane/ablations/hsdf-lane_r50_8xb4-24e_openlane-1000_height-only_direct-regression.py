# HSDF formulation ablation, row "Direct regression" (height-map supervision only): the HSDF
# (field + rendering) is replaced by DirectHeightViewTransform, which regresses H from the same
# dense feature volume with the same height loss (L_render; there is no field for L_hsdf/L_eik).
_base_ = ['./hsdf-lane_r50_8xb4-24e_openlane-1000_height-only_hsdf.py']
model = dict(
    view_transform=dict(
        _delete_=True,
        type='DirectHeightViewTransform',
        in_channels={{_base_.embed_dims}},
        sampler={{_base_.view_transform.sampler}},
        loss_render={{_base_.view_transform.loss_render}}))
