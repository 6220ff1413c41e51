"""The installed package is found the way ros2 run finds it (ament index)."""
import os
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from rhex_flip.model.params import load_robot, load_surface


def test_package_share_directory_holds_package_xml_and_config():
    share = Path(get_package_share_directory("rhex_flip"))
    assert (share / "package.xml").is_file()
    assert (share / "config" / "robot.yaml").is_file()
    assert (share / "config" / "surfaces" / "linoleum.yaml").is_file()
    # The installed copies are what nodes read: they must load and validate.
    assert load_robot(share / "config" / "robot.yaml").m == 8.5
    assert load_surface(share / "config" / "surfaces" / "linoleum.yaml").mu_t == 0.39


def test_every_config_file_is_installed():
    share = Path(get_package_share_directory("rhex_flip"))
    src = Path(__file__).resolve().parents[1] / "config"
    for f in src.rglob("*"):
        if f.is_file():
            assert (share / "config" / f.relative_to(src)).is_file(), f


def test_executables_are_in_lib_rhex_flip():
    lib = Path(get_package_prefix("rhex_flip")) / "lib" / "rhex_flip"
    assert (lib / "duty_mapper").is_file() and os.access(lib / "duty_mapper", os.X_OK)


def test_messages_package_is_registered():
    share = Path(get_package_share_directory("rhex_flip_msgs"))
    assert (share / "msg" / "MotorDuty.msg").is_file()
    assert (share / "action" / "SelfRight.action").is_file()
