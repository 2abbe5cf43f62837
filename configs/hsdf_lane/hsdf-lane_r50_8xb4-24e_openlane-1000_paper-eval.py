# hsdf-lane_r50_8xb4-24e_openlane-1000.py evaluated as the paper reports it: OpenLaneMetric
# mode='bevlanedet' (the BEV-LaneDet/HeightLane evaluation: 3-tap z smoothing, GT lanes <= 3 m
# dropped, no category) instead of the official kit. The same switch on any OpenLane config:
#   --cfg-options val_evaluator.0.mode=bevlanedet test_evaluator.0.mode=bevlanedet
_base_ = ['./hsdf-lane_r50_8xb4-24e_openlane-1000.py']
val_evaluator = [
    dict(type='OpenLaneMetric', mode='bevlanedet', data_root={{_base_.data_root}},
         scenario_lists={{_base_.scenario_lists}}),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
