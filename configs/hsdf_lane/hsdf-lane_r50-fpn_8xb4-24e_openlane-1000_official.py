# The official code's switches: loads and reproduces the released FPN checkpoint, trains with
# the authors' schedule (cosine stepped per epoch) and FPN initialisation (PyTorch's default) and
# evaluates as the paper reports it (the BEV-LaneDet variant of the OpenLane kit). The OpenLane
# kit itself:
#   --cfg-options val_evaluator.0.mode=official test_evaluator.0.mode=official
_base_ = [
    './hsdf-lane_r50-fpn_8xb4-24e_openlane-1000.py',
    '../_base_/models/hsdf-lane_official-switches.py'
]
model = {{_base_.official_fpn_switches}}
param_scheduler = [
    dict(s, **_base_.official_cosine) if s['type'] == 'CosineAnnealingLR' else s
    for s in _base_.param_scheduler
]
val_evaluator = [
    dict(m, **_base_.official_openlane_metric) if m['type'] == 'OpenLaneMetric' else m
    for m in _base_.val_evaluator
]
test_evaluator = val_evaluator
