# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
from .apollo_authors_splits import (AUTHORS_SPLITS_DIR, authors_apollo_splits,
                                    write_authors_apollo_splits)
from .apollo_converter import apollo_info_path, create_apollo_infos
from .openlane_converter import create_openlane_infos, openlane_info_path

__all__ = [
    'AUTHORS_SPLITS_DIR', 'apollo_info_path', 'authors_apollo_splits', 'create_apollo_infos',
    'create_openlane_infos', 'openlane_info_path', 'write_authors_apollo_splits'
]
