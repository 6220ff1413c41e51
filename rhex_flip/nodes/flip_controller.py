"""flip_controller: the four on-robot controller nodes in one process.

attitude_estimator, toe_stiction_detector, thrust_optimizer and duty_mapper,
unchanged, on one EventsExecutor and one LocalBus (rhex_flip.nodes.local_bus):
each sample goes down the chain by direct calls, and a topic goes out through
DDS only while someone outside listens. The recommended way to run the
controller on the robot (latency and CPU: README, Results); parameters are
given per node as usual (--params-file with node sections, or /**).
"""
from rhex_flip import suite
from rhex_flip.nodes.base import main_for_all


def main(args=None):
    raise SystemExit(main_for_all([suite.node_class(n) for n in suite.CONTROLLER_NODES], args))


if __name__ == "__main__":
    main()
