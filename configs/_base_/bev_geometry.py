# BEV grid and network input of HSDF-Lane: the single definition every config refers to.
# Dataset bases inherit this file; experiment configs pass it to the model with
#   model = dict(bev_grid={{_base_.bev_grid}}, input_size={{_base_.input_size}},
#                aux_head_2d=dict(output_size={{_base_.image_target_size}}))
# (mmengine forbids the same key in two sibling bases, so the model base does not inherit it).
# Rows cover forward 3..103 m (row 0 farthest), columns lateral -12..12 m (column 0 leftmost).
bev_grid = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)
input_size = (600, 800)  # (H, W) of the network input; intrinsics are rescaled to it
image_target_size = (144, 256)  # (h, w) of the 2D auxiliary head's targets and outputs
