# The geometry core with the official code's switches (released checkpoints).
_base_ = ['./hsdf-geometry_openlane-grid.py']
view_transform = dict(
    sampler=dict(placement='fixed_spacing', projection_convention='official'),
    renderer=dict(learnable_tau=False),
    loss_eikonal=dict(reduction='pair_mean'))
