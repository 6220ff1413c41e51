"""ROS domains claimed per machine (trial.domains): runs side by side never share one, a dead run's is free."""
import os
import subprocess
import sys

from rhex_flip.trial import domains

CLAIM = ("import sys; from rhex_flip.trial import domains; "
         "print(domains.claim(int(sys.argv[1]), range(int(sys.argv[2]), int(sys.argv[3])))); "
         "sys.stdout.flush(); sys.stdin.read()")


def _claim_in_another_process(preferred, among=domains.DOMAINS):
    """(its process, holding the claim until its stdin closes; the domain it claimed)."""
    p = subprocess.Popen([sys.executable, "-c", CLAIM, str(preferred), str(among.start), str(among.stop)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    if not line:
        return p, p.communicate("")[1]
    return p, int(line)


def test_a_domain_held_elsewhere_is_skipped_and_free_again_once_its_holder_exits():
    mine = domains.claim(57)
    try:
        other, theirs = _claim_in_another_process(mine)
        assert theirs != mine and theirs in domains.DOMAINS   # the next free one, not ours
        other.kill()                                           # however it ends, the kernel drops its lock
        other.wait()
        again, d = _claim_in_another_process(theirs)
        assert d == theirs
        again.communicate("")
    finally:
        domains.release(mine)
    after, d = _claim_in_another_process(mine)
    assert d == mine
    after.communicate("")


def test_the_lock_folder_is_opened_to_every_user_only_by_the_run_that_makes_it(monkeypatch, tmp_path):
    """Two users' first runs racing: the one that finds the folder made (by the other, whose folder it may
    not chmod) still claims a domain; the one that makes it opens it to all, like /tmp."""
    def not_ours(path, mode):
        raise PermissionError(f"chmod {path}: Operation not permitted")

    class MadeByAnotherJustAfterWeLooked(type(tmp_path)):
        def is_dir(self):
            return False
    monkeypatch.setattr(domains, "LOCK_DIR", MadeByAnotherJustAfterWeLooked(tmp_path / "made_by_another_user"))
    domains.LOCK_DIR.mkdir(mode=0o700)
    monkeypatch.setattr(domains.os, "chmod", not_ours)
    theirs = domains.claim(150, range(150, 160))
    domains.release(theirs)
    monkeypatch.undo()
    monkeypatch.setattr(domains, "LOCK_DIR", tmp_path / "ours")
    mine = domains.claim(150, range(150, 160))
    domains.release(mine)
    assert (theirs, mine) == (150, 150) and domains.LOCK_DIR.stat().st_mode & 0o7777 == 0o1777


def test_a_sweep_worker_takes_the_next_free_domain_and_says_which(monkeypatch):
    from rhex_flip.trial import sweep
    monkeypatch.setenv("ROS_DOMAIN_ID", "0")
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    held, theirs = _claim_in_another_process(33)
    try:
        got = sweep.join_domain(theirs)
        assert got != theirs and got in domains.DOMAINS
        assert int(os.environ["ROS_DOMAIN_ID"]) == got
        domains.release(got)
    finally:
        held.communicate("")


def test_with_every_domain_held_a_claim_is_an_error_not_a_shared_domain():
    held = [domains.claim(90, range(90, 92)), domains.claim(91, range(90, 92))]
    try:
        assert sorted(held) == [90, 91]
        proc, err = _claim_in_another_process(90, range(90, 92))
        assert proc.returncode != 0 and "every ROS domain 90-91 is held by another run" in err, err
    finally:
        for d in held:
            domains.release(d)
