# OpenLane lane3d_300 (300 segments, the ablation subset); its scenario lists have no prefix.
_base_ = ['./openlane-1000.py']
version = 'lane3d_300'
scenario_lists = dict(
    up_down='lane3d_300/test/up_down.txt',
    curve='lane3d_300/test/curve.txt',
    extreme_weather='lane3d_300/test/extreme_weather.txt',
    night='lane3d_300/test/night.txt',
    intersection='lane3d_300/test/intersection.txt',
    merge_split='lane3d_300/test/merge_split.txt')
train_dataloader = dict(dataset=dict(version=version))
val_dataloader = dict(dataset=dict(version=version))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='OpenLaneMetric', mode='official', data_root={{_base_.data_root}},
         scenario_lists=scenario_lists),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
