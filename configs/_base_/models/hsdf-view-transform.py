# The HSDF geometry core (paper Sec. 3.2-3.3): dense vertical sampling -> HSDF MLP -> rendering.
# Paper settings: theta 5 deg, delta_z 1.5 m, uniform placement (eq. 3), learnable tau0 = 0.3,
# eikonal normalised per valid GT cell (eq. S12). The official-code switches are
# placement='fixed_spacing', projection_convention='official', learnable_tau=False and
# loss_eikonal.reduction='pair_mean' (see docs/paper_vs_official.md).
# lambda_geo = 10 and lambda_eik = 0.1 give the loss weights 10, 10 and 10 * 0.1.
view_transform = dict(
    type='HSDFViewTransform',
    in_channels=1024,
    sampler=dict(
        type='DenseVerticalSampler',
        max_slope_deg=5.0,
        z_resolution=1.5,
        placement='uniform',
        projection_convention='paper'),
    field=dict(
        type='HSDFField',
        compress_channels=256,
        hidden_channels=256,
        last_hidden_channels=128,
        num_frequencies=6,
        layer1_norm=False),
    renderer=dict(type='HSDFRenderer', tau0=0.3, learnable_tau=True, tau_clip=(0.3, 3.0)),
    loss_render=dict(type='HSDFRenderLoss', beta=1.0, loss_weight=10.0),
    loss_field=dict(type='HSDFFieldLoss', beta=1.0, loss_weight=10.0),
    loss_eikonal=dict(type='HSDFEikonalLoss', reduction='cell_mean', loss_weight=1.0))
