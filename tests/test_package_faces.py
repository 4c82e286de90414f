"""Every package face (``__init__.py`` listing names that load on first use) names something that exists."""

import importlib
import pkgutil

import pytest

import uncertnav_env

PACKAGES = sorted(
    name for _, name, is_pkg in pkgutil.walk_packages(uncertnav_env.__path__, "uncertnav_env.") if is_pkg
)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_name_of_a_face_resolves(package):
    face = importlib.import_module(package)
    assert [name for name in getattr(face, "__all__", ()) if not hasattr(face, name)] == []


def test_a_face_refuses_a_name_it_does_not_hold():
    with pytest.raises(AttributeError, match="'uncertnav_env.world' has no attribute 'lidar_solids'"):
        importlib.import_module("uncertnav_env.world").lidar_solids  # noqa: B018
