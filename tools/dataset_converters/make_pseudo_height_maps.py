# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Pseudo height maps for the paper's weak-supervision rows E and F (docs/paper_experiments.md).

Writes HSDF-Lane height maps ``<out-dir>/heightmap_<split>/<segment>/<ts>.npy`` ((2, H, W)
float32 on the BEV grid: channel 0 height in metres, channel 1 the 0/1 valid mask; invalid
cells hold 0) for every OpenLane annotation ``<data-root>/<version>/<split>/<segment>/<ts>.json``.

* ``lanes`` (row E): from the 3D lane annotations alone. The visible lane points are resampled
  every ``--spacing`` metres along each lane; the surface is the piecewise-linear interpolation
  of their heights over the Delaunay triangulation of their (x, y) positions (exact for any
  planar road, linear between lanes across the road and between the points along them); cells
  outside the lanes' convex hull but within ``--lateral-margin`` metres of a lane point take the
  height of the nearest lane point. The mask marks exactly these cells (inside the hull or
  within the margin): where the lanes support a surface estimate.
* ``lidar`` (row F): raw single-frame LiDAR plus the lanes. Per frame
  ``<lidar-dir>/<segment>/<ts>.npy`` ((N, >= 3) array) or ``.bin`` (float32, ``--bin-columns``
  values per point), x, y, z first, in the Waymo **vehicle** frame (x forward, y left, z up), the
  frame of the annotation's ``extrinsic``; OpenLane does not distribute the point clouds with
  the images. The points are moved to the ground frame, binned into the BEV cells and each cell
  with at least ``--min-points`` points gets a robust height: the median of its points no higher
  than ``--inlier-band`` above the cell's lower quartile (points on cars, poles and vegetation
  above the road are dropped). A LiDAR cell is kept when it lies within ``--road-margin`` of the
  lane-derived region and, where the lane surface exists, within ``--max-deviation`` of it
  (off-road returns are rejected); every other cell of the lane-derived mask is filled with the
  lane surface.

Usage:
    python tools/dataset_converters/make_pseudo_height_maps.py lanes --data-root data/openlane \
        --split training --out-dir data/openlane/pseudo_height_maps/lane_derived
    python tools/dataset_converters/make_pseudo_height_maps.py lidar --data-root data/openlane \
        --split training --lidar-dir data/openlane/lidar \
        --out-dir data/openlane/pseudo_height_maps/lidar_lane
    # add --compare-gt to print the MAE against the dense maps under <data-root>/heightmap_<split>

The computation is ``hsdf_lane/datasets/converters/pseudo_height_maps.py``, imported after the
arguments are parsed (it imports torch), so ``--help`` answers at once.
"""
import argparse
import os.path as osp
from typing import Dict, List, Optional

DEFAULT_GRID_CONFIG = osp.join(osp.dirname(osp.dirname(osp.dirname(osp.abspath(__file__)))),
                               'configs', '_base_', 'bev_geometry.py')


def parse_args(argv: Optional[List[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('mode', choices=['lanes', 'lidar'], help='row E or row F')
    parser.add_argument('--data-root', required=True)
    parser.add_argument('--out-dir', required=True, help='gets heightmap_<split>/...')
    parser.add_argument('--split', default='training')
    parser.add_argument('--version', default='lane3d_1000')
    parser.add_argument('--lidar-dir', help='<segment>/<timestamp>.npy|.bin (lidar mode)')
    parser.add_argument('--bin-columns', type=int, default=4)
    parser.add_argument('--grid-config', default=DEFAULT_GRID_CONFIG,
                        help='config whose bev_grid the maps are written on')
    parser.add_argument('--spacing', type=float, default=0.5)
    parser.add_argument('--lateral-margin', type=float, default=3.0)
    parser.add_argument('--min-points', type=int, default=2)
    parser.add_argument('--inlier-band', type=float, default=0.3)
    parser.add_argument('--road-margin', type=float, default=3.0)
    parser.add_argument('--max-deviation', type=float, default=1.0)
    parser.add_argument('--workers', type=int, default=0, help='0 = in this process')
    parser.add_argument('--compare-gt', action='store_true',
                        help='print MAE/RMSE against <data-root>/heightmap_<split>')
    args = parser.parse_args(argv)
    if args.mode == 'lidar' and not args.lidar_dir:
        parser.error('lidar mode needs --lidar-dir')
    return args


def main(argv: Optional[List[str]] = None) -> Dict[str, float]:
    args = parse_args(argv)
    from projects.HSDF_Lane.hsdf_lane.datasets.converters.pseudo_height_maps import \
        make_pseudo_height_maps
    return make_pseudo_height_maps(args)


if __name__ == '__main__':
    main()
