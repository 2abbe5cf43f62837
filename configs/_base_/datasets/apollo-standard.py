# Apollo-Sim 3D lanes (Gen-LaneNet), the Gen-LaneNet split files
# data_splits/<split>/{train,test}.json (splits_dir; a config on the HSDF-Lane authors' splits,
# which tools/create_data.py apollo --split-source authors writes, sets
# dataset=dict(splits_dir='authors_splits') in each loader), height maps map/<folder>/<id>.npy.
# Images are 1920 x 1080 with a fixed K. ann_file='auto' takes the info file of
# tools/create_data.py apollo from the data root when it is there (see openlane-1000.py).
_base_ = ['./openlane-1000.py']
dataset_type = 'ApolloLaneDataset'
data_root = 'data/apollo/'
apollo_split = 'standard'
# The OpenLane training pipeline without its 3 m lane-length filter (min_lane_length=0):
# neither the paper nor the official Apollo pipeline drops short lanes. mmengine replaces lists
# instead of merging them, so the base's list is copied with that one value changed (_base_ is
# the merged base config while this file runs).
train_pipeline = [
    dict(step, min_lane_length=0.0) if step['type'] == 'GenerateBEVLaneTargets' else step
    for step in _base_.train_pipeline
]
train_dataloader = dict(
    dataset=dict(_delete_=True, type=dataset_type, data_root=data_root, split=apollo_split,
                 subset='train', splits_dir='data_splits', ann_file='auto',
                 bev_grid={{_base_.bev_grid}},
                 pipeline=train_pipeline))
val_dataloader = dict(
    dataset=dict(_delete_=True, type=dataset_type, data_root=data_root, split=apollo_split,
                 subset='test', splits_dir='data_splits', ann_file='auto',
                 bev_grid={{_base_.bev_grid}},
                 pipeline={{_base_.test_pipeline}}, test_mode=True))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='ApolloLaneMetric'),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
