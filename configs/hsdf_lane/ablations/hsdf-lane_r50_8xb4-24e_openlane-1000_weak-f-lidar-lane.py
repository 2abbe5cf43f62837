# Weak supervision, row F: single-frame raw LiDAR points + 3D lanes, made by
#   python tools/dataset_converters/make_pseudo_height_maps.py lidar --data-root data/openlane \
#       --split training --lidar-dir data/openlane/lidar \
#       --out-dir data/openlane/pseudo_height_maps/lidar_lane
# (OpenLane does not distribute the point clouds: see docs/paper_experiments.md for the expected
# per-frame files).
_base_ = ['../hsdf-lane_r50_8xb4-24e_openlane-1000.py']
train_dataloader = dict(
    dataset=dict(data_prefix=dict(img='images', height_map='pseudo_height_maps/lidar_lane')))
