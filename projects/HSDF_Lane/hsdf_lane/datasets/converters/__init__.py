# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .apollo_converter import apollo_info_path, create_apollo_infos
from .openlane_converter import create_openlane_infos, openlane_info_path

__all__ = ['apollo_info_path', 'create_apollo_infos', 'create_openlane_infos', 'openlane_info_path']
