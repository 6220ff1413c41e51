"""The suite's five nodes in one process, on one executor (the launch-free set-up).

Used by tests and by ``flip_trial --single-process``: the same node classes the
installed executables run, given the same parameter files (config/robot.yaml,
config/surfaces/<surface>.yaml) and per-node overrides, all in one rclpy
context so that several graphs can coexist in one test session.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import rclpy
import yaml

from rhex_flip import suite
from rhex_flip.model.params import config_dir, surface_path
from rhex_flip.nodes.base import make_executor
from rhex_flip.nodes.local_bus import LocalBus

NODES = {name: suite.node_class(name) for name in suite.NODES}   # name -> node class
CONTROLLER_NODES = suite.CONTROLLER_NODES


def graph_parameters(surface: str = "linoleum", controller: str = "model_based", seed: int = 1,
                     clock_mode: str = "lockstep", sim_params_file: str | None = None,
                     overrides: dict | None = None) -> dict:
    """The per-node ros__parameters of a flip trial, as a parameter-file mapping."""
    lockstep = clock_mode == "lockstep"
    # Lockstep: every input of a sample will come, so wait for it (determinism), and lose none (reliable).
    common = {"use_sim_time": lockstep, "input_sync_timeout": 1.0 if lockstep else 0.005,
              "sensor_qos": "reliable" if lockstep else "sensor_data"}
    doc = {name: {"ros__parameters": dict(common)} for name in NODES}
    # Lockstep never steps without the answer while the graph is alive (a loaded
    # machine must not change the outcome); 2 s bounds the wait when a node died.
    doc["rhex_sim"]["ros__parameters"].update(seed=seed, clock_mode=clock_mode, autostart=False,
                                              lockstep_answer_timeout=2.0)
    if sim_params_file:
        doc["rhex_sim"]["ros__parameters"]["sim_params_file"] = str(sim_params_file)
    doc["thrust_optimizer"]["ros__parameters"]["controller"] = controller
    for node, values in (overrides or {}).items():
        doc.setdefault(node, {"ros__parameters": dict(common)})["ros__parameters"].update(values)
    return doc


def parameter_files(surface: str, doc: dict, directory: str | os.PathLike) -> list[str]:
    """robot.yaml, the surface file and a generated file with doc, in override order."""
    path = Path(directory) / "trial_parameters.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=True))
    return [str(config_dir() / "robot.yaml"), str(surface_path(surface)), str(path)]


def ros_args(files: list[str]) -> list[str]:
    args = ["--ros-args"]
    for f in files:
        args += ["--params-file", f]
    return args


class InProcessGraph:
    """rclpy context + the five nodes + one EventsExecutor; use as a context manager."""

    def __init__(self, surface: str = "linoleum", controller: str = "model_based", seed: int = 1,
                 clock_mode: str = "lockstep", sim_params_file: str | None = None, overrides: dict | None = None,
                 nodes=tuple(NODES)):
        self._tmp = tempfile.TemporaryDirectory(prefix="rhex_graph_")
        doc = graph_parameters(surface, controller, seed, clock_mode, sim_params_file, overrides)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=ros_args(parameter_files(surface, doc, self._tmp.name)))
        self.nodes = {}
        bus = LocalBus()   # the controller nodes hand samples on directly, as in flip_controller
        try:
            for name in nodes:
                kwargs = {"bus": bus} if name in CONTROLLER_NODES else {}
                self.nodes[name] = NODES[name](context=self.context, **kwargs)
        except BaseException:
            self.close()
            raise
        self.executor = make_executor(self.context)
        for n in self.nodes.values():
            self.executor.add_node(n)

    def add_node(self, node):
        self.executor.add_node(node)

    def spin_once(self, timeout: float = 0.01):
        self.executor.spin_once(timeout_sec=timeout)

    def close(self):
        for n in self.nodes.values():
            n.destroy_node()
        self.nodes = {}
        self.context.try_shutdown()
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

