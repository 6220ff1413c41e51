"""Simulated RHex 1.5 on MuJoCo (pure Python, no ROS): see simulator.Simulator."""
from .sim_params import SimParams, load_sim_params
from .ground_truth import GroundTruth
from .simulator import DutyRejections, Pose, Sample, Simulator

__all__ = ["DutyRejections", "GroundTruth", "Pose", "Sample", "SimParams", "Simulator", "load_sim_params"]
