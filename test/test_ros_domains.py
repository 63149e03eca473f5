"""The tests' ROS domain ids: inside 1..101, held exclusively, shared with scripts/with_env.sh."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import conftest

from ros_domains import FIRST_ID, LAST_ID, acquire_domain

ROOT = Path(__file__).resolve().parents[1]


def test_the_session_holds_its_domain_id_inside_the_safe_range():
    session = conftest.SESSION_DOMAIN.domain_id
    assert FIRST_ID <= session <= LAST_ID <= 101
    assert os.environ["ROS_DOMAIN_ID"] == str(session)
    # Asked from the session's own id, the allocator must pass it by: it is held.
    with acquire_domain(session - FIRST_ID) as other:
        assert other.domain_id != session
        assert FIRST_ID <= other.domain_id <= LAST_ID


def test_no_id_is_handed_out_twice_and_a_released_one_is_free_again():
    leases = [acquire_domain(conftest.SESSION_DOMAIN.domain_id) for _ in range(5)]
    try:
        ids = [lease.domain_id for lease in leases]
        assert len(set(ids)) == 5 and conftest.SESSION_DOMAIN.domain_id not in ids
        assert all(FIRST_ID <= i <= LAST_ID for i in ids)
        freed = leases.pop()
        freed.release()
        assert not freed.held
        with acquire_domain(freed.domain_id - FIRST_ID) as again:
            assert again.domain_id == freed.domain_id
    finally:
        for lease in leases:
            lease.release()


def test_with_env_holds_the_id_it_picks_while_its_command_runs():
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    proc = subprocess.Popen([str(ROOT / "scripts" / "with_env.sh"), "bash", "-c",
                             "echo $ROS_DOMAIN_ID; exec sleep 60"],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        picked = int(proc.stdout.readline())
        assert FIRST_ID <= picked <= LAST_ID
        assert picked != conftest.SESSION_DOMAIN.domain_id
        with acquire_domain(picked - FIRST_ID) as other:  # held by the command: passed by
            assert other.domain_id != picked
    finally:
        proc.kill()
        proc.wait(timeout=10)
