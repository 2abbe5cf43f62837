# Maximum slope angle ablation (supplement, OpenLane-300): theta = 4 deg (paper default 5),
# delta_z stays 1.5 m, so N_max follows eq. 2.
_base_ = ['../hsdf-lane_r50_8xb4-24e_openlane-300.py']
model = dict(view_transform=dict(sampler=dict(max_slope_deg=4.0)))
