# Weak supervision (supplement, full OpenLane), row E: height maps interpolated from the 3D lane
# annotations only, made by
#   python tools/dataset_converters/make_pseudo_height_maps.py lanes --data-root data/openlane \
#       --split training --out-dir data/openlane/pseudo_height_maps/lane_derived
# Training reads them (data_prefix.height_map holds heightmap_training/); validation keeps the
# dense LiDAR height maps, so the height metrics are measured against the dense ground truth.
_base_ = ['../hsdf-lane_r50_8xb4-24e_openlane-1000.py']
train_dataloader = dict(
    dataset=dict(data_prefix=dict(img='images', height_map='pseudo_height_maps/lane_derived')))
