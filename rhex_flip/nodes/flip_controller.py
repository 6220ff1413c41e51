"""flip_controller: the four on-robot controller nodes in one process.

attitude_estimator, toe_stiction_detector, thrust_optimizer and duty_mapper,
unchanged, on one EventsExecutor. Measured by latency_bench (README, Results),
it answers at about half the latency and CPU of four processes: most of the
difference is the cost of sending through DDS. The recommended way to run the
controller on the robot;
parameters are given per node as usual (--params-file with node sections, or /**).
"""
from rhex_flip import suite
from rhex_flip.nodes.base import main_for_all


def main(args=None):
    raise SystemExit(main_for_all([suite.node_class(n) for n in suite.CONTROLLER_NODES], args))


if __name__ == "__main__":
    main()
