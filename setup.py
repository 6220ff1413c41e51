"""ament_python build of rhex_flip: the package, its executables and config/."""
import os
import runpy
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "rhex_flip"


def config_files():
    """Every file under config/, installed to share/rhex_flip/ with its sub-path."""
    out = {}
    for path in glob("config/**/*", recursive=True):
        if os.path.isfile(path):
            out.setdefault(os.path.join("share", PACKAGE, os.path.dirname(path)), []).append(path)
    return sorted(out.items())


# Each node and tool: executable name -> module:function (the suite's catalogue, rhex_flip/suite.py).
EXECUTABLES = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)), PACKAGE, "suite.py"))["EXECUTABLES"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *config_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="rhex_flip developers",
    maintainer_email="dev@rhex-flip.invalid",
    description="Model-based dynamic self-righting for RHex 1.5 (ROS 2 Jazzy).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={"console_scripts": [f"{n} = {t}" for n, t in EXECUTABLES.items()]},
)
