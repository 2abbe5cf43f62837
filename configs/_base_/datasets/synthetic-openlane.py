# The synthetic OpenLane-format dataset (tools/create_synthetic_openlane.py): the same
# layout, JSON fields, frames and height maps as OpenLane, so the OpenLane dataset, pipelines and
# metrics apply unchanged. Generate it with e.g.
#   python tools/create_synthetic_openlane.py --out-dir data/synthetic_openlane \
#       --num-train 800 --num-val 100 --seed 0
_base_ = ['./openlane-1000.py']
data_root = 'data/synthetic_openlane/'
synthetic_scenario_lists = dict(  # no intersections on the synthetic roads
    up_down='lane3d_1000/test/1000_up_down.txt',
    curve='lane3d_1000/test/1000_curve.txt',
    extreme_weather='lane3d_1000/test/1000_extreme_weather.txt',
    night='lane3d_1000/test/1000_night.txt',
    merge_split='lane3d_1000/test/1000_merge_split.txt')
train_dataloader = dict(dataset=dict(data_root=data_root))
val_dataloader = dict(dataset=dict(data_root=data_root))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='OpenLaneMetric', mode='official', data_root=data_root,
         scenario_lists=synthetic_scenario_lists),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
