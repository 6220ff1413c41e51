"""ament_python build of rhex_flip: the package, its executables and config/."""
import os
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


# Each node and tool: executable name -> module:function.
EXECUTABLES = {
    "rhex_sim": "rhex_flip.nodes.rhex_sim:main",
    "attitude_estimator": "rhex_flip.nodes.attitude_estimator:main",
    "toe_stiction_detector": "rhex_flip.nodes.toe_stiction_detector:main",
    "thrust_optimizer": "rhex_flip.nodes.thrust_optimizer:main",
    "duty_mapper": "rhex_flip.nodes.duty_mapper:main",
    "flip_controller": "rhex_flip.nodes.flip_controller:main",
    "flip_trial": "rhex_flip.trial.flip_trial:main",
    "flip_record": "rhex_flip.trial.recorder:main",
    "flip_report": "rhex_flip.trial.report:main",
    "flip_model_fit": "rhex_flip.trial.model_fit_report:main",
    "flip_sweep": "rhex_flip.trial.sweep:main",
    "model_bench": "rhex_flip.bench.model_bench:main",
    "sim_bench": "rhex_flip.bench.sim_bench:main",
    "latency_bench": "rhex_flip.bench.latency_bench:main",
    "open_loop_tuning": "rhex_flip.bench.open_loop_tuning:main",
}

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
