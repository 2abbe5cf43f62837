# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
"""Package metadata lives in setup.cfg."""
from setuptools import setup

setup()
