# The HSDF geometry core on the OpenLane/HeightLane BEV grid (used by tools/check_geometry.py).
_base_ = ['../_base_/bev_geometry.py', '../_base_/models/hsdf-view-transform.py']
custom_imports = dict(imports=['projects.HSDF_Lane.hsdf_lane'], allow_failed_imports=False)
default_scope = 'mmdet3d'
view_transform = dict(
    sampler=dict(bev_grid={{_base_.bev_grid}}, input_size={{_base_.input_size}}))
