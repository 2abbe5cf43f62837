# Apollo-Sim 3D lanes (Gen-LaneNet), official split files data_splits/<split>/{train,test}.json,
# height maps map/<folder>/<id>.npy. Images are 1920 x 1080 with a fixed K.
_base_ = ['./openlane-1000.py']
dataset_type = 'ApolloLaneDataset'
data_root = 'data/apollo/'
apollo_split = 'standard'
train_dataloader = dict(
    dataset=dict(_delete_=True, type=dataset_type, data_root=data_root, split=apollo_split,
                 subset='train', bev_grid={{_base_.bev_grid}},
                 pipeline={{_base_.train_pipeline}}))
val_dataloader = dict(
    dataset=dict(_delete_=True, type=dataset_type, data_root=data_root, split=apollo_split,
                 subset='test', bev_grid={{_base_.bev_grid}},
                 pipeline={{_base_.test_pipeline}}, test_mode=True))
test_dataloader = val_dataloader
val_evaluator = [
    dict(type='ApolloLaneMetric'),
    dict(type='HeightMapMetric', bev_grid={{_base_.bev_grid}})
]
test_evaluator = val_evaluator
