"""Simulator of a pendulum-type impact vibration absorber, with a ROS 2 node and tools."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
from xml.etree import ElementTree

__all__ = ['__version__']

_DISTRIBUTION = 'pendimpact_ros'


def _read_version() -> str:
    """
    Return the package version, which is written once, in package.xml.

    Installed copies (pip, colcon) carry it in their metadata.  A source tree has no metadata
    of its own but has package.xml beside the package folder; that file is read first when it
    is there, because the metadata found on sys.path may then belong to another, installed
    copy of a different version.
    """
    manifest = Path(__file__).resolve().parent.parent / 'package.xml'
    if manifest.is_file():
        version = ElementTree.parse(manifest).getroot().findtext('version')
        if version and version.strip():
            return version.strip()
    try:
        return metadata.version(_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return '0+unknown'


__version__ = _read_version()
