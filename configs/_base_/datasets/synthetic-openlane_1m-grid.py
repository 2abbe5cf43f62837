# The synthetic set (synthetic-openlane.py) at the CPU demo's scale: the paper's BEV window at a
# 1.0 m resolution (100 x 24 cells), a 288 x 192 network input and 48 x 72 2D targets. The height
# maps on disk stay on the 0.5 m grid (file_bev_grid); LoadLaneHeightMap block-averages them onto
# bev_grid. Only the resolution is overridden: the ranges come from configs/_base_/bev_geometry.py.
_base_ = ['./synthetic-openlane.py']
file_bev_grid = {{_base_.bev_grid}}
bev_grid = dict(resolution=1.0)
input_size = (192, 288)
image_target_size = (48, 72)
