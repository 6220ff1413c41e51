"""Flip trials end to end: the five nodes (in this process, or as the installed
executables), lockstep on sim time, recorded to a bag that two readers open."""
import contextlib
import functools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.executors import SingleThreadedExecutor
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock as ClockMsg

from rhex_flip.model.motor import motor_torque_limits
from rhex_flip.model.params import load_robot
from rhex_flip.sim.sim_params import load_sim_params
from rhex_flip.trial.bag_io import load_trial
from rhex_flip.trial.metrics import MIN_COVERAGE
from rhex_flip.trial.processes import TrialError, executable
from rhex_flip.trial.runner import TrialOptions, run_trial
from rhex_flip_msgs.msg import FlipState
from ros_helpers import RosContext

# [s] a flip_trial subprocess's bound: past the trial's own wall_timeout, so that its message, not ours, says why
TRIAL_TIMEOUT = TrialOptions().wall_timeout + 60.0
FAST_TOPICS = ["/imu/data_raw", "/imu/data", "/joint_states", "/motor/duty", "/rhex/hip_torque", "/rhex/attitude",
               "/rhex/toe_contact", "/rhex/flip_state", "/rhex/ground_truth", "/clock"]


@pytest.fixture(scope="module")
def linoleum_trial(tmp_path_factory):
    bag = tmp_path_factory.mktemp("trial") / "linoleum"
    summary = run_trial(TrialOptions(surface="linoleum", single_process=True, bag=str(bag)))
    return summary


def test_linoleum_model_based_flips_in_one_thrust_with_the_tail_down(linoleum_trial):
    s = linoleum_trial
    assert s.success, s.message
    assert s.thrusts == 1 and len(s.thrust_apex) == 1 and s.retried is False
    assert 1.37 < s.max_pitch < 1.5 and abs(s.max_pitch - 1.4234) > 1e-4   # the truth's, not the FLIPPED threshold
    assert s.tail_lift_max <= 0.010 and 0.0 <= s.stick_delay <= 0.030


def test_every_commanded_torque_within_motor_limits_at_that_speed(linoleum_trial):
    robot = load_robot()
    with AnyReader([Path(linoleum_trial.bag)]) as r:
        def by_stamp(topic):
            out = {}
            for c, _, raw in r.messages(connections=[c for c in r.connections if c.topic == topic]):
                m = r.deserialize(raw, c.msgtype)
                out[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m
            return out
        torque, joints, battery = by_stamp("/rhex/hip_torque"), by_stamp("/joint_states"), by_stamp("/battery")
    v_times = np.array(sorted(battery))
    checked = 0
    for stamp, cmd in torque.items():
        js = joints.get(stamp)
        assert js is not None, "every torque command answers a joint state sample"
        tau = np.asarray(cmd.motor_torque)
        assert np.all(np.isfinite(tau))
        # the voltage the controller had: the newest battery message before this sample
        v = battery[v_times[max(0, np.searchsorted(v_times, stamp, side="left") - 1)]].voltage
        lo, hi = motor_torque_limits(robot, np.asarray(js.velocity), v)
        assert np.all(tau >= lo - 1e-9) and np.all(tau <= hi + 1e-9), (stamp, tau, lo, hi)
        checked += 1
    assert checked > 300


def test_bag_holds_every_topic_at_its_rate_for_rosbags_and_mcap(linoleum_trial):
    bag = Path(linoleum_trial.bag)
    trial = load_trial(bag)  # rosbags
    for topic in FAST_TOPICS:
        st = trial.topics[topic]
        assert st.count > 400, topic
        assert st.rate == pytest.approx(500.0, rel=0.02), (topic, st.rate)
    assert trial.topics["/battery"].count > 0 and trial.topics["/diagnostics"].count > 0
    counts = {}
    with open(next(bag.glob("*.mcap")), "rb") as f:  # independently: mcap + mcap-ros2-support
        for schema, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=FAST_TOPICS + ["/battery"]):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/rhex/flip_state":
                assert decoded.controller == "model_based"
    assert counts == {t: trial.topics[t].count for t in FAST_TOPICS + ["/battery"]}


def test_same_seed_same_trial_in_separate_processes(linoleum_trial, tmp_path):
    """The installed executables as five processes (what ros2 run starts) flip the same way."""
    s = run_trial(TrialOptions(surface="linoleum", bag=str(tmp_path / "procs")))
    assert s.success and s.thrusts == linoleum_trial.thrusts
    assert s.max_pitch == pytest.approx(linoleum_trial.max_pitch, abs=1e-6)
    assert s.sim_time == linoleum_trial.sim_time   # recorded to the same sample, whenever the result arrived


def flip_trial_exe():
    return executable("flip_trial")


def test_flip_trial_json_summary_is_the_last_line_and_its_graph_keeps_to_its_own_domain(tmp_path):
    """A trial beside a running graph (here: this test's domain) does not talk to it."""
    proc = subprocess.Popen([flip_trial_exe(), "--single-process", "--controller", "open_loop", "--no-report",
                             "--bag", str(tmp_path / "ol"), "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    heard = {"trial": 0, "tester": 0}
    with RosContext() as ctx:
        node = rclpy.create_node("neighbour", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        def on_clock(msg):
            heard["tester" if msg.clock.sec == 4242 else "trial"] += 1
        node.create_subscription(ClockMsg, "/clock", on_clock, 10)
        pub = node.create_publisher(ClockMsg, "/clock", 10)
        deadline, next_pub = time.monotonic() + 300, 0.0
        while proc.poll() is None and time.monotonic() < deadline:
            if time.monotonic() > next_pub:              # the neighbour's own traffic, 10 Hz: heard
                pub.publish(ClockMsg(clock=Time(sec=4242)))
                next_pub = time.monotonic() + 0.1
            ex.spin_once(timeout_sec=0.05)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr[-3000:]
    assert heard["tester"] > 0 and heard["trial"] == 0, heard
    assert "ROS domain " in stderr and f"ROS domain {os.environ['ROS_DOMAIN_ID']} " not in stderr
    summary = json.loads(stdout.strip().splitlines()[-1])
    for key in ("surface", "controller", "success", "thrusts", "max_pitch", "flip_time", "tail_lift_max",
                "stick_delay", "thrust_apex", "thrust_peak_energy", "bag"):
        assert key in summary
    assert summary["controller"] == "open_loop" and summary["success"] is False
    # measured, not thresholds: the truth's largest pitch, one apex per thrust, the tail corner's height
    assert summary["max_pitch"] == pytest.approx(max(summary["thrust_apex"]), abs=1e-9)
    assert len(summary["thrust_apex"]) == summary["thrusts"] and 0.0 <= summary["tail_lift_max"] < 0.05
    assert Path(summary["bag"]).is_dir()


def test_flip_trial_refuses_unknown_surface_with_clear_message(tmp_path):
    out = subprocess.run([flip_trial_exe(), "--surface", "moon_dust", "--bag", str(tmp_path / "x")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "moon_dust" in out.stderr and "linoleum" in out.stderr


def test_sigint_mid_trial_leaves_a_bag_with_every_message_up_to_the_stop(tmp_path):
    bag = tmp_path / "cut"
    proc = subprocess.Popen([flip_trial_exe(), "--no-report", "--bag", str(bag)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and "THRUST_I" not in (line := proc.stderr.readline()):
        assert line or proc.poll() is None, "flip_trial ended before the thrust"
    os.killpg(proc.pid, signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 0
    trial = load_trial(bag)
    imu, duty = trial.topics["/imu/data_raw"], trial.topics["/motor/duty"]
    assert imu.count > 300
    # Every sample up to the stop is there: no gap in the 500 Hz stream, and a duty answer to each up to the
    # duty stream's end. The two streams end a few samples apart: the answers in flight when the recorder
    # stopped (3 once in CI).
    def stamps(topic):
        with AnyReader([bag]) as r:
            return sorted(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                          for m in (r.deserialize(raw, c.msgtype)
                                    for c, _, raw in r.messages(connections=[c for c in r.connections
                                                                             if c.topic == topic])))
    imu_ns, duty_ns = stamps("/imu/data_raw"), stamps("/motor/duty")
    assert len(imu_ns) == imu.count and len(duty_ns) == duty.count
    gaps = np.diff(imu_ns)
    assert gaps.max() <= 2_000_000 + 1000, gaps.max()
    assert set(k for k in imu_ns if duty_ns[0] <= k <= duty_ns[-1]) <= set(duty_ns)
    assert abs(imu_ns[-1] - duty_ns[-1]) <= 20_000_000 and abs(imu_ns[0] - duty_ns[0]) <= 20_000_000


def test_a_stalled_lockstep_graph_names_the_node_it_waits_for():
    from types import SimpleNamespace
    from rhex_flip.trial.runner import waited_on
    assert "rhex_sim" in waited_on(SimpleNamespace(t=-math.inf, attitude={}, t_answered=-math.inf))
    at = SimpleNamespace(t=1.0, attitude={998_000_000: 0.0}, t_answered=0.998)
    assert waited_on(at).startswith("attitude_estimator")
    at.attitude[10**9] = 0.0
    assert waited_on(at).startswith("toe_stiction_detector or thrust_optimizer")
    at.t_answered = 1.0
    assert waited_on(at).startswith("duty_mapper or rhex_sim")


def test_samples_that_stop_after_the_result_end_the_linger_within_the_stall_timeout():
    """The simulator's silence can bring the result first (an abort on stale inputs); recording on after it
    waited for sim time that never came, up to the 300 s wall timeout (seen in CI)."""
    from types import SimpleNamespace

    from rhex_flip.trial.runner import _linger
    client = SimpleNamespace(t=1.0, t_first=0.0, t_answered=0.998, t_final=None)
    executor = SimpleNamespace(spin_once=lambda timeout_sec: time.sleep(timeout_sec))
    killer = SimpleNamespace(poll=lambda _client: None)
    opts = TrialOptions(realtime=True, stall_timeout=0.3, after_flip=1.0)
    t0 = time.monotonic()
    with pytest.raises(TrialError, match="no sample from rhex_sim for 0.3 s"):
        _linger(executor, client, opts, t0, killer)
    assert time.monotonic() - t0 < 5.0


@pytest.mark.parametrize("t_result", [0.552, 0.556, 0.570])
def test_the_linger_ends_after_flip_past_the_final_state_whenever_the_result_arrives(t_result):
    """The result's arrival varies by samples from run to run; the final FlipState's stamp does not. Its
    message may come after the result: until then the result's arrival stands in."""
    from types import SimpleNamespace

    from rhex_flip.trial.runner import _linger
    client = SimpleNamespace(t=t_result, t_first=0.0, t_answered=t_result, t_final=None)

    def spin_once(timeout_sec):   # one 2 ms sample a spin; the final state (stamped 0.550) heard at 0.580
        client.t = client.t_answered = round(client.t + 0.002, 6)
        if client.t >= 0.580:
            client.t_final = 0.550
    opts = TrialOptions(after_flip=1.0)
    _linger(SimpleNamespace(spin_once=spin_once), client, opts, time.monotonic(), SimpleNamespace(poll=lambda c: None))
    assert client.t == pytest.approx(1.550)


def _hand_flip_state(client, t, phase, thrusts=0, max_pitch=0.0):
    """Hand the trial's client a FlipState stamped t [s], as its subscription would."""
    m = FlipState(phase=phase, thrust_count=thrusts, max_pitch=max_pitch)
    m.header.stamp = Time(sec=int(t), nanosec=round((t % 1) * 1e9))
    client.on_state(m)


def test_a_result_that_never_comes_gives_way_to_the_final_flip_state_after_the_grace(monkeypatch):
    """In real time on a slow machine the action's answers came seconds late or never while the topics flowed
    (CI: the robot flipped, 'stopped before the result'). The attempt's final FlipState stands in after
    RESULT_GRACE, with its thrusts, max pitch and a duration from the sample before the attempt left IDLE;
    states from before the goal went out belong to no verdict, and a result that came wins."""
    from types import SimpleNamespace

    from rclpy.task import Future

    from rhex_flip.trial import runner
    from rhex_flip_msgs.msg import FlipState
    with RosContext() as ctx:
        client = runner._Client(ctx, None)

        state = functools.partial(_hand_flip_state, client)
        state(0.4, FlipState.IDLE)
        state(0.5, FlipState.ABORTED, 1, 0.9)   # an earlier attempt's end
        state(0.9, FlipState.IDLE)
        goal = runner._Goal(client, None, TrialOptions(), None)
        client.expect_attempt()
        goal.goal_future = Future()             # sent, never answered
        assert goal._verdict_from_state() is None
        state(0.998, FlipState.IDLE)
        for t, phase in ((1.0, FlipState.START), (1.2, FlipState.THRUST_I)):
            state(t, phase, 1)
        state(1.556, FlipState.FLIPPED, 1, 1.43)
        assert goal._verdict_from_state() is None           # within the grace
        monkeypatch.setattr(runner, "RESULT_GRACE", 0.0)
        verdict = goal._verdict_from_state()
        assert verdict.result.success and verdict.result.thrusts == 1
        assert verdict.result.max_pitch == pytest.approx(1.43)
        assert verdict.result.duration == pytest.approx(1.556 - 0.998)
        assert "verdict from rhex/flip_state" in verdict.result.message
        goal.result_future = Future()
        goal.result_future.set_result(SimpleNamespace(result="the server's"))
        assert goal._verdict_from_state() is None
        assert goal._await_result().result == "the server's"
        client.destroy_node()


def test_without_the_result_and_the_final_flip_state_the_goals_final_status_gives_the_verdict(monkeypatch):
    """A client seconds behind lost the one-sample ABORTED from its subscription's history and never had the
    result (a real-time trial on this VM: 'stopped before the result' after 35 s, the bag's goal status
    ABORTED). The goal's final status stands in RESULT_GRACE after it was first seen, with the attempt's
    highest thrust count and max pitch; a status not yet final, or a final state that came, takes precedence."""
    from types import SimpleNamespace

    from action_msgs.msg import GoalStatus
    from rclpy.task import Future

    from rhex_flip.trial import runner
    from rhex_flip_msgs.msg import FlipState
    with RosContext() as ctx:
        client = runner._Client(ctx, None)

        state = functools.partial(_hand_flip_state, client)
        state(0.5, FlipState.ABORTED, 3, 1.1)   # an earlier attempt's: not this goal's peak
        goal = runner._Goal(client, None, TrialOptions(), None)
        client.expect_attempt()
        goal.goal_future, goal.result_future = Future(), Future()   # accepted, the result never comes
        goal.handle = SimpleNamespace(status=GoalStatus.STATUS_EXECUTING)
        state(0.998, FlipState.IDLE)
        for t, phase, n, pitch in ((1.0, FlipState.START, 0, 0.0), (1.2, FlipState.THRUST_I, 1, 0.5),
                                   (1.6, FlipState.DESCENT, 1, 0.92), (2.0, FlipState.THRUST_II, 2, 0.92)):
            state(t, phase, n, pitch)
        monkeypatch.setattr(runner, "RESULT_GRACE", 0.0)
        assert goal._verdict_from_state() is None           # still executing
        state(2.1, FlipState.IDLE)                          # the ABORTED between was lost
        goal.handle.status = GoalStatus.STATUS_ABORTED
        first = goal._verdict_from_state()                  # the grace starts when the status is first seen
        verdict = first or goal._verdict_from_state()
        assert not verdict.result.success and verdict.result.thrusts == 2
        assert verdict.result.max_pitch == pytest.approx(0.92)
        assert verdict.result.duration == pytest.approx(2.1 - 0.998)
        assert "verdict from the goal's status ABORTED" in verdict.result.message
        state(2.2, FlipState.FLIPPED, 2, 1.43)              # a final state seen wins over the status
        assert goal._verdict_from_state().result.success
        client.destroy_node()


def test_a_goal_neither_accepted_nor_refused_ends_the_drive_after_sim_timeout():
    """Real time on a loaded 2-core machine: the goal's answer came 55-180 s late (the simulator stepping on
    the wall clock all the while), and a trial ran into the 300 s wall timeout. Unanswered for sim_timeout
    of sim time, the drive ends with no result and says why; an answer within it is waited for."""
    from types import SimpleNamespace

    from rclpy.task import Future

    from rhex_flip.trial import runner
    client = SimpleNamespace(t=1.0)
    goal = runner._Goal(client, None, TrialOptions(realtime=True, sim_timeout=12.0), None)
    goal.goal_future, goal.t_sent = Future(), 1.0
    for t in (1.0, 6.0, 12.99):
        client.t = t
        assert goal._await_acceptance() is runner._WAIT
    client.t = 13.01
    verdict = goal._await_acceptance()
    assert verdict.result is None and "neither accepted nor refused within 12 s" in verdict.why
    assert "t = 1.000 s" in verdict.why


def test_a_start_service_that_never_answers_ends_the_trial_with_its_name():
    """rhex_sim frozen before its start (SIGSTOP) answers no rhex_sim/start: the call gives up, named."""
    from std_srvs.srv import Trigger

    from rhex_flip.trial.runner import _call
    with RosContext() as ctx:
        node = rclpy.create_node("silent_start_client", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        server = rclpy.create_node("silent_start_server", context=ctx)
        server.create_service(Trigger, "rhex_sim/start", lambda req, res: None)   # registered, never spun
        client = node.create_client(Trigger, "rhex_sim/start")
        t0 = time.monotonic()
        with pytest.raises(TrialError, match="rhex_sim/start did not answer within 0.5 s"):
            _call(node, executor, client, {}, timeout=0.5)
        assert time.monotonic() - t0 < 10.0
        for n in (node, server):
            n.destroy_node()


def test_a_graph_that_has_not_answered_yet_gets_the_startup_allowance_not_the_stall_timeout(monkeypatch):
    """Before sim time first advances it may stand (lockstep offers the first sample again until the graph
    has matched): the limit is STARTUP_STALL, also once the optimizer has answered (under load the duty mapper
    had not matched its torque topic yet); once the simulator has stepped on an answer, stall_timeout."""
    from types import SimpleNamespace

    from rhex_flip.trial import runner
    monkeypatch.setattr(runner, "STARTUP_STALL", 0.6)
    client = SimpleNamespace(t=0.0, t_first=0.0, t_answered=0.0, attitude={0: 0.0}, t0_ns=0, sim_lockstep="")
    watch = runner._StallWatch(client, TrialOptions(stall_timeout=0.2))
    time.sleep(0.35)
    watch.check()   # past stall_timeout, within the allowance: no error
    time.sleep(0.35)
    with pytest.raises(TrialError, match="for 0.6 s .*waiting for duty_mapper or rhex_sim"):
        watch.check()
    client.t = client.t_answered = 0.002
    client.attitude[2_000_000] = 0.0
    client.sim_lockstep = "held at t = 0.000 s: the follower has reached t = -0.200 s, more than 0.1 s behind"
    watch = runner._StallWatch(client, TrialOptions(stall_timeout=0.2))
    time.sleep(0.3)
    with pytest.raises(TrialError, match="for 0.2 s .*rhex_sim says: held at t = 0.000 s: the follower"):
        watch.check()


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "real time"])
def test_a_trial_whose_simulator_stops_ends_within_the_stall_timeout_and_names_it(tmp_path, realtime,
                                                                                  monkeypatch):
    """rhex_sim frozen (SIGSTOP; in lockstep mid-thrust, in real time at the first answer the trial's client
    takes, before its goal goes): sim time stops; the trial ends stall_timeout later, not at the 300 s wall
    timeout, and names the end of the chain it waits on (in real time: the simulator)."""
    from rhex_flip.trial import runner
    stopped = []

    def freeze_the_simulator(phase, *_):
        # Real time: not at a flip state. A client seconds behind (loaded make test) took the first one after
        # the flip, and the samples already queued carried the trial to its end without a stall.
        if (realtime or phase == "THRUST_I") and not stopped:
            pids = subprocess.run(["pgrep", "-P", str(os.getpid()), "-f", "lib/rhex_flip/rhex_sim"],
                                  capture_output=True, text=True).stdout.split()
            assert len(pids) == 1, pids
            stopped.append(int(pids[0]))
            os.kill(stopped[0], signal.SIGSTOP)

    t0 = time.monotonic()
    try:
        # lockstep: the sample's answer chain ends at the duty mapper and the simulator; or, stopped between
        # publishing a sample's ground truth and its IMU message (seen once in CI), at the estimator
        match = ("no sample from rhex_sim for 3 s" if realtime else
                 "sim time stopped .* waiting for (duty_mapper or rhex_sim|attitude_estimator)")
        if realtime:
            on_torque = runner._Client.on_torque

            def on_torque_then_freeze(client, m):
                on_torque(client, m)
                freeze_the_simulator(None)
            monkeypatch.setattr(runner._Client, "on_torque", on_torque_then_freeze)
        with pytest.raises(TrialError, match=match):
            run_trial(TrialOptions(bag=str(tmp_path / "stall"), stall_timeout=3.0, realtime=realtime),
                      progress=None if realtime else freeze_the_simulator)
    finally:
        for pid in stopped:   # the trial's clean-up has SIGKILLed it, 5 s after its SIGINT went unheard
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
    assert stopped and time.monotonic() - t0 < 60.0


def test_node_processes_end_with_a_trial_that_crashed(tmp_path):
    """A trial process that dies without its clean-up (a crash, SIGKILL) leaves no node running."""
    code = ("import os, sys; from pathlib import Path; from rhex_flip.trial.processes import start_process; "
            f"p = start_process('duty_mapper', [sys.argv[1]], Path({str(tmp_path)!r})); print(p.pid, flush=True); "
            "import time; time.sleep(3); os._exit(1)")
    exe = executable("duty_mapper")
    out = subprocess.run([sys.executable, "-c", code, exe], capture_output=True, text=True, timeout=60)
    pid = int(out.stdout.split()[0])
    deadline = time.monotonic() + 30.0   # its clean stop on SIGTERM, on a loaded machine (10 s failed once in CI)
    while time.monotonic() < deadline and Path(f"/proc/{pid}").exists() and \
            Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z":
        time.sleep(0.1)
    assert not Path(f"/proc/{pid}").exists() or Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"


def test_a_real_time_trial_counts_its_time_from_its_first_sample_on_the_wall_clock():
    """Real-time stamps are wall-clock: the goal waits 1 s from the first sample (it went at once, and was
    refused as 'no sensor data yet'), and the recorder logs on the wall clock (the bags had log times of 0)."""
    from rhex_flip.trial.runner import _Client
    from rhex_flip_msgs.msg import BodyState
    with RosContext() as ctx:
        client = _Client(ctx, None, realtime=True)
        assert client.get_parameter("use_sim_time").value is False
        wall_ns = time.time_ns()
        for dt in (0.0, 0.5):
            m = BodyState(toe_contact=[False] * 3, toe_stuck=[False] * 3)
            ns = wall_ns + int(dt * 1e9)
            m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
            client.on_truth(m)
            assert client.t == pytest.approx(dt, abs=1e-9)
        assert client.get_clock().now().nanoseconds >= wall_ns - 10**9
        client.destroy_node()


def _real_time_trial(tmp_path, *args):
    """flip_trial --realtime (installed) with args; its JSON summary, the wall-clock window it ran in, the bag's
    /imu/data_raw, /joint_states and /rhex/hip_torque as (log time, stamp) arrays [s]."""
    t0 = time.time()
    out = subprocess.run([flip_trial_exe(), "--realtime", "--no-report", "--json", "--bag", str(tmp_path / "rt"),
                          *args], capture_output=True, text=True,
                         timeout=TRIAL_TIMEOUT)
    t1 = time.time()
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    topics = {}
    with AnyReader([Path(summary["bag"])]) as reader:
        for topic in ("/imu/data_raw", "/joint_states", "/rhex/hip_torque"):
            conns = [c for c in reader.connections if c.topic == topic]
            rows = [(t * 1e-9, reader.deserialize(raw, c.msgtype).header.stamp) for c, t, raw in reader.messages(conns)]
            topics[topic] = np.array([(log, s.sec + s.nanosec * 1e-9) for log, s in rows])
    return summary, (t0, t1), topics, out.stderr


def _check_real_time_bag(window, topics):
    """Log times on the wall clock, inside the run; stamps too; late ticks skip a sample. Of the samples the
    simulator published (the union of its two sensor streams) either stream may miss some only where the
    recorder lagged: a reliable writer keeps 0.2 s (STREAM_HISTORY), so the first sample recorded after a gap
    was taken at least ~0.2 s after its stamp (on a loaded machine the trial's recorder fell 40 % behind; idle
    it lost 0 in 9 of 10 runs). Returns the share of the published samples each stream lost, and the share of
    the periods the simulator published a sample in (a rate: it measures the machine)."""
    t0, t1 = window
    for topic, rows in topics.items():
        log, stamp = rows[:, 0], rows[:, 1]
        assert t0 < log.min() and log.max() < t1, topic          # real log times (they were 0)
        assert t0 < stamp.min() and stamp.max() < t1, topic      # stamped on the wall clock
        assert np.all(np.diff(log) >= 0) and np.all(np.diff(stamp) > 0), topic
    us = {t: np.round(topics[t][:, 1] * 1e6).astype(np.int64) for t in ("/imu/data_raw", "/joint_states")}
    published = np.array(sorted(set(us["/imu/data_raw"]) | set(us["/joint_states"])))  # [us] one sample's in both
    lost = {}
    for topic, stamps in us.items():
        missing = np.setdiff1d(published, stamps)
        missing = missing[missing < stamps[-1]]                  # not those published after its last take
        after = np.searchsorted(stamps, missing)                 # the first sample recorded after each missing one
        lag = topics[topic][after, 0] - topics[topic][after, 1]  # [s] log time - stamp
        assert np.all(lag >= 0.1), (topic, len(missing), float(lag.min()))   # lost only behind a lag
        lost[topic] = len(missing) / len(published)
    periods = round((published[-1] - published[0]) * 1e-6 / 0.002) + 1
    return lost, len(published) / periods


def _kept_real_time(bag: Path) -> bool:
    """The controller's inputs never went stale (its log has no such warning): the machine kept the loop's
    500 Hz. On a machine that cannot (measured here on a slower 2-core machine: the controller process at
    92 % of a core, p99 24 ms) the flip's outcome measures the machine, not the controller."""
    log = (bag / "logs" / "flip_controller.log").read_text(errors="replace")
    return "stale input" not in log and "IMU gap" not in log


def test_a_real_time_trial_of_the_robots_set_up_flips_and_records_on_the_wall_clock(tmp_path):
    """The real-time default: rhex_sim + flip_controller under SCHED_FIFO 50 (10/10 flips, README). Where the
    loop kept 500 Hz under FIFO it must flip in one thrust with the tail down; otherwise (no CAP_SYS_NICE, a
    slow or loaded machine) the trial must still end and record. The recorder, in the trial's process on the
    default scheduler, may lose samples only behind a lag (_check_real_time_bag): how many is a rate of the
    machine (0 in 9 of 10 runs idle; 5.7 % in CI on a slower machine, 31-38 % loaded: README), not judged."""
    from rhex_flip.nodes.scheduling import fifo_allowed
    summary, window, topics, stderr = _real_time_trial(tmp_path, "--seed", "3")
    assert "rhex_sim + flip_controller" in stderr
    _, published = _check_real_time_bag(window, topics)
    if fifo_allowed():
        assert "SCHED_FIFO 50" in stderr
        # The loop kept 500 Hz: no stale input, and samples in at least half the periods (idle here 70-100 %,
        # late ticks mostly as the graph stops; 34 % once in a full test run on this machine).
        if _kept_real_time(Path(summary["bag"])) and published >= 0.5:
            assert summary["success"] and summary["thrusts"] == 1, summary["message"]
            if summary["truth_coverage"] >= MIN_COVERAGE:   # else the starved client has no figure to judge
                assert summary["tail_lift_max"] < 0.01
            else:
                assert summary["tail_lift_max"] is None and "ground truth of" in summary["message"]


def test_a_real_time_trial_in_one_process_runs_and_records_on_the_wall_clock(tmp_path):
    """One process, one thread for the five nodes, the trial's client and its recorder: it runs and records
    (it flipped 1 of 3 here: the thread needs about 3 ms per 2 ms period, README)."""
    summary, window, topics, stderr = _real_time_trial(tmp_path, "--single-process", "--seed", "3")
    assert "one process" in stderr
    assert summary["thrusts"] >= 1 and summary["message"], summary
    _check_real_time_bag(window, topics)   # published: 26-60 % of the periods (it measures the machine)


def test_an_autonomous_trial_sends_no_goal_and_the_optimizer_flips_the_robot_itself(tmp_path):
    out = subprocess.run([flip_trial_exe(), "--autonomous", "--single-process", "--no-report", "--json",
                          "--bag", str(tmp_path / "auto")], capture_output=True, text=True,
                         timeout=TRIAL_TIMEOUT)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["thrusts"] == 1 and summary["message"] == "flipped (auto_right)"
    with AnyReader([Path(summary["bag"])]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/rhex/flip_state", "/self_right/_action/status")]
        msgs = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)]
    states = [m for topic, m in msgs if topic == "/rhex/flip_state"]
    assert not any(topic.startswith("/self_right") and m.status_list for topic, m in msgs)   # no goal
    first = next(s for s in states if s.autonomous)
    # started by auto_right after its 2 s delay at rest (the robot settles, then the gate's 0.2 s of rest)
    assert first.header.stamp.sec + first.header.stamp.nanosec * 1e-9 >= 2.0
    assert any(s.autonomous and s.phase == s.FLIPPED for s in states)


def test_samples_the_controller_did_not_answer_keep_its_last_state_within_the_hold():
    """A lost IMU message leaves its sample without an answer: its ground truth still counts, in the phase
    the controller last answered, for up to STATE_HOLD (as long as the machine rides out a gap)."""
    from rhex_flip.trial import runner
    robot, period = load_robot(), 0.002
    c = runner._Client.__new__(runner._Client)
    c.truth, c.states, c.models = {}, {}, {}
    for ms in range(0, 3000, 2):
        ns = int(ms * 1e6)
        lift = 0.05 if 1200 <= ms < 1210 else 0.0     # the tail corner up 5 cm for 10 ms of Thrust II
        pitch = 0.5 if ms > 1000 else 0.0
        c.truth[ns] = (pitch, robot.d * np.sin(pitch) + robot.h * np.cos(pitch) + lift, False, False, 10.0)
        if ms % 20 != 0 and not 1200 <= ms < 1210:    # 10 % of the samples unanswered, and those of the lift
            c.states[ns] = (FlipState.IDLE if ms <= 1000 else FlipState.THRUST_II, 1)
            c.models[ns] = 0
    figures = c.measured(robot, period)
    assert figures["truth_coverage"] == 1.0 and figures["tail_lift_max"] == pytest.approx(0.05, abs=1e-6)
    hold_ms = runner.STATE_HOLD * 1e3
    for ms in range(1100, int(1100 + 3 * hold_ms), 2):   # the controller silent 3 holds long: not filled
        c.states.pop(int(ms * 1e6), None)
    figures = c.measured(robot, period)
    assert figures["truth_coverage"] == pytest.approx(1 - (2 * hold_ms) / 2000, abs=0.01)


def test_ground_truth_figures_need_most_of_the_attempts_samples():
    """A starved real-time client that saw the start of the flip and the robot lying upright afterwards must
    not report the final pitch as the flip's maximum: below MIN_COVERAGE the figures are None, and it says so."""
    from types import SimpleNamespace

    from rhex_flip.trial import runner
    robot, period = load_robot(), 0.002

    def client(stamps_ms):
        c = runner._Client.__new__(runner._Client)   # the figures need only its dictionaries
        c.truth, c.states, c.models = {}, {}, {}
        for ms in stamps_ms:
            ns = int(ms * 1e6)
            pitch = 3.14 if ms > 1600 else min(1.45, 1.45 * (ms - 1000) / 550) if ms > 1000 else 0.0
            phase = FlipState.IDLE if ms <= 1000 else FlipState.FLIPPED if ms >= 1550 else FlipState.THRUST_II
            c.truth[ns] = (pitch, 0.1, False, False, 10.0)
            c.states[ns], c.models[ns] = (phase, 1), 0
        return c
    whole = client(range(0, 3000, 2))
    figures = whole.measured(robot, period)
    assert figures["truth_coverage"] == 1.0 and figures["max_pitch"] == pytest.approx(1.45)
    starved = client(list(range(0, 1100, 2)) + list(range(1800, 3000, 20)))   # lost the flip, then 1 in 10
    figures = starved.measured(robot, period)
    assert figures == {"truth_coverage": pytest.approx((50 + 60) / 1000, abs=0.01)}
    summary = runner.TrialSummary("linoleum", "model_based", 1)
    starved.peak_energy, starved.friction, starved.t = 10.0, None, 3.0
    starved.attitude = {}
    verdict = runner._Finished(SimpleNamespace(success=True, thrusts=1, max_pitch=1.43, message="flipped",
                                               duration=0.55))
    starved.upright = lambda: True
    runner._fill_summary(summary, starved, verdict, TrialOptions(), SimpleNamespace(record=lambda: None),
                         load_sim_params())
    assert summary.max_pitch == 1.43 and summary.peak_energy is None and summary.tail_lift_max is None
    assert "ground truth of 11 % of the attempt's samples" in summary.message
