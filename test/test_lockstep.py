"""The simulated hardware's lockstep protocol and message faults, without ROS."""
import math

from rhex_flip.sim.lockstep import Action, FollowerPace, Lockstep
from rhex_flip.sim.message_faults import SensorMessageFaults


def test_steps_only_on_the_answer_to_the_awaited_sample():
    lock = Lockstep(answer_timeout=0.2)
    assert lock.released(0.0, awaited=100, wall=0.0)
    assert not lock.answer(99)              # an older answer does not release the step
    assert lock.answer(100) and lock.ever_answered
    assert not lock.answer(100)             # a repeated answer steps once
    assert lock.before_step(0.0) is Action.STEP


def test_a_sample_without_imu_awaits_no_answer():
    lock = Lockstep(answer_timeout=0.2)
    assert not lock.released(0.002, awaited=None, wall=0.0) and lock.answered


def test_an_unanswered_sample_is_offered_again_until_the_graph_is_up_then_stepped_past():
    lock = Lockstep(answer_timeout=0.2)
    lock.released(0.0, 100, wall=10.0)
    assert lock.timeout(10.1) is Action.NONE
    assert lock.timeout(10.3) is Action.REPUBLISH    # never answered: the controller is not up
    lock.offered_again(10.3)
    assert lock.timeout(10.4) is Action.NONE
    lock.answer(100)
    lock.released(0.002, 102, wall=11.0)
    assert lock.timeout(11.3) is Action.STEP         # answered before: a lost answer, step on


def test_pauses_once_the_pause_sample_is_out_and_a_start_resumes():
    lock = Lockstep(answer_timeout=0.2, pause_at=1.0)
    lock.released(0.998, 998, wall=0.0)
    lock.answer(998)
    assert lock.before_step(0.998) is Action.STEP
    lock.released(1.0, 1000, wall=0.0)
    lock.answer(1000)
    assert lock.before_step(1.0) is Action.PAUSE and not lock.running
    assert lock.timeout(100.0) is Action.NONE        # paused: no timeout steps
    assert lock.start() is Action.STEP and lock.running
    assert lock.before_step(1.0) is Action.STEP      # the pause happens once


def test_the_pause_waits_for_a_sample_that_will_be_answered():
    """A trial sends its goal once the controller answered the pause sample: one without IMU never is."""
    lock = Lockstep(answer_timeout=0.2, pause_at=1.0)
    lock.released(1.0, None, wall=0.0)              # the IMU message of the 1.0 s sample was dropped
    assert lock.before_step(1.0) is Action.STEP
    lock.released(1.002, 1002, wall=0.0)
    lock.answer(1002)
    assert lock.before_step(1.002) is Action.PAUSE


def test_a_start_that_overtakes_the_pause_cancels_it():
    lock = Lockstep(answer_timeout=0.2, pause_at=1.0)
    assert lock.start() is Action.NONE and lock.pause_at == 0.0


def test_not_autostarted_the_first_start_publishes():
    lock = Lockstep(answer_timeout=0.2, running=False)
    assert lock.timeout(5.0) is Action.NONE
    assert lock.start() is Action.PUBLISH


def test_holds_while_the_follower_lags_and_steps_when_it_catches_up():
    lock = Lockstep(answer_timeout=0.2, follower_window=0.05)
    assert lock.before_step(0.1) is Action.HOLD and lock.held
    assert lock.timeout(100.0) is Action.NONE
    assert lock.follower(0.02, 0.1) is Action.NONE   # still 80 ms behind
    assert lock.follower(0.06, 0.1) is Action.STEP and not lock.held


def test_a_follower_that_lost_the_samples_after_its_last_report_still_releases_the_hold():
    # The simulator steps until the follower is 50 ms behind; the follower got samples 1..23 but lost 24-30
    # (the last paced report was sample 20): the count alone would leave both waiting for ever.
    lock, pace = Lockstep(answer_timeout=0.2, follower_window=0.05), FollowerPace(every=5)
    reported = [k for k in range(1, 24) if pace.sample(k * 2_000_000) is not None]
    assert reported == [5, 10, 15, 20]
    lock.follower(0.040, 0.040)
    assert lock.before_step(0.092) is Action.HOLD   # sample 46 is due, the follower is at 40 ms
    assert pace.refresh() == 23 * 2_000_000 and pace.refresh() is None   # the newest, once
    assert lock.follower(23 * 0.002, 0.092) is Action.STEP


def test_says_what_it_waits_for():
    lock = Lockstep(answer_timeout=0.2, follower_window=0.05, running=False)
    assert lock.describe(1.0, 0.0) == "paused at t = 1.000 s until rhex_sim/start"
    lock.start()
    lock.released(1.002, awaited=1_002_000_000, wall=10.0)
    assert lock.describe(1.002, 13.5) == "awaiting the answer to the sample at t = 1.002 s for 3.5 s of wall time"
    lock.answer(1_002_000_000)
    assert lock.describe(1.002, 13.5) == "stepping at t = 1.002 s"
    lock.follower(0.9, 1.002)
    assert lock.before_step(1.002) is Action.HOLD
    assert lock.describe(1.002, 14.0) == ("held at t = 1.002 s: the follower has reached t = 0.900 s, more than "
                                          "0.05 s behind")


def test_reset_forgets_what_was_released():
    lock = Lockstep(answer_timeout=0.2, pause_at=1.0)
    lock.released(1.5, 1500, 0.0)
    lock.answer(1500)
    lock.reset()
    assert lock.released_t == -math.inf and not lock.ever_answered
    assert lock.before_step(0.0) is Action.STEP


def test_latency_releases_whole_periods_later_in_order():
    f = SensorMessageFaults(latency=0.004)
    for k in range(4):
        f.push(k * 0.002, k, f"js{k}", f"imu{k}")
        out = list(f.due(k * 0.002))
        assert out == ([] if k < 2 else [(k - 2, f"js{k - 2}", f"imu{k - 2}")])
    f.clear()
    assert list(f.due(1.0)) == []


def test_no_latency_releases_at_once():
    f = SensorMessageFaults()
    f.push(0.0, 7, "js", None)
    assert list(f.due(0.0)) == [(7, "js", None)]


def test_imu_drops_are_seeded_and_at_the_rate():
    a, b = SensorMessageFaults(imu_drop_rate=0.1, seed=3), SensorMessageFaults(imu_drop_rate=0.1, seed=3)
    drops = [a.drop_imu() for _ in range(5000)]
    assert drops == [b.drop_imu() for _ in range(5000)]
    assert 0.08 < sum(drops) / len(drops) < 0.12
    assert not any(SensorMessageFaults(seed=3).drop_imu() for _ in range(100))
