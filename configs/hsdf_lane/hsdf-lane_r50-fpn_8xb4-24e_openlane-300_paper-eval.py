# hsdf-lane_r50-fpn_8xb4-24e_openlane-300.py evaluated as the paper reports it: OpenLaneMetric
# mode='bevlanedet' (the BEV-LaneDet/HeightLane evaluation: 3-tap z smoothing, GT lanes <= 3 m
# dropped, no category) instead of the official kit; the evaluators are otherwise the base's.
# The same switch on any OpenLane config:
#   --cfg-options val_evaluator.0.mode=bevlanedet test_evaluator.0.mode=bevlanedet
_base_ = ['./hsdf-lane_r50-fpn_8xb4-24e_openlane-300.py']
# mmengine replaces lists instead of merging them: the base's evaluator list, OpenLaneMetric
# changed (_base_ is the merged base config while this file runs).
val_evaluator = [
    dict(metric, mode='bevlanedet') if metric['type'] == 'OpenLaneMetric' else metric
    for metric in _base_.val_evaluator
]
test_evaluator = val_evaluator
