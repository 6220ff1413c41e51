"""rhex_flip: model-based dynamic self-righting (back flip) for RHex 1.5.

The controller, estimators and simulator are plain Python + numpy modules
(`rhex_flip.model`, ...); the ROS 2 nodes under `rhex_flip.nodes` are thin
shells over them.
"""
