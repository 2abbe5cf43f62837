# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Build the HSDF geometry core from a config and check it on analytic road surfaces.

For each analytic surface h(x, y) the exact field s = z - h is rendered with the configured
sampler and renderer (eq. 6-8); the rendered height map must reproduce h. The hard read-out
``z_k`` of the sample nearest to the surface is printed beside it to show what the continuous
residual of eq. 8 buys. Finally the whole view transform runs once on a random feature map
seen by a Waymo-like camera, and the output shapes and time are printed.

Usage:
    python tools/check_geometry.py configs/hsdf_lane/hsdf-geometry_openlane-grid.py

torch, mmengine and the plugin are imported after the arguments are parsed (the check is
``hsdf_lane/utils/geometry_check.py``).
"""
import argparse

from projects.HSDF_Lane.hsdf_lane_core.tool_config import add_config_args, load_config


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('config', help='config with `view_transform` or `model.view_transform`')
    add_config_args(parser, data_root=False)
    parser.add_argument('--tolerance', type=float, default=1e-3,
                        help='maximum allowed rendering error in metres')
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    cfg = load_config(args)
    # torch, mmengine and the plugin load here, after the arguments
    from projects.HSDF_Lane.hsdf_lane.utils.geometry_check import check_geometry
    worst = check_geometry(cfg)
    status = 'OK' if worst <= args.tolerance else 'FAILED'
    print(f'{status}: worst rendering error {worst:.2e} m (tolerance {args.tolerance:.0e} m)')
    if status != 'OK':
        raise SystemExit(1)


if __name__ == '__main__':
    main()
