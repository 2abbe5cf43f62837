# Study of docs/cpu_demo.md ("Diagnosis"): the CPU demo with a height-gradient loss on the
# rendered map (HeightGradientLoss: Smooth L1, beta 1 cm, between neighbouring-cell differences
# of the prediction and the GT), added to the paper's losses. Not part of the paper: it asks
# whether supervising the slope directly reduces the flattening the study measured.
_base_ = ['../hsdf-lane_r18-tiny_1xb4-demo_synthetic-openlane.py']

model = dict(
    view_transform=dict(
        loss_height_gradient=dict(type='HeightGradientLoss', beta=0.01, loss_weight=10.0)))
