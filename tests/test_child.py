"""The helper process a run owns (core/fast/child.py): replies, a failure in it, its end."""

import os
import signal

import pytest

from regrow.core.fast.child import Child, ChildEnded


@pytest.mark.slow
def test_a_child_replies_raises_what_failed_in_it_and_ends_with_close():
    c = Child("from regrow.core.fast.child import serve; serve({fd}, int)", "parser")
    c.send("42")
    assert c.recv() == 42
    c.send("forty-two")
    with pytest.raises(ChildEnded, match="the parser failed in its process") as failed:
        c.recv()
    assert isinstance(failed.value.__cause__, ValueError)
    c.send("7")                                   # it goes on after a failure
    assert c.recv() == 7
    c.close()
    assert c.process.returncode == 0              # it ended when its socket closed
    c.close()                                     # a second close does nothing
    with pytest.raises(ChildEnded, match="was closed"):
        c.send("1")


def test_a_child_that_was_killed_is_a_clear_error():
    c = Child("from regrow.core.fast.child import serve; serve({fd}, int)", "parser")
    c.process.kill()
    c.process.wait()
    with pytest.raises(ChildEnded, match=r"the parser process .*exit code -9"):
        c.send("1")
        c.recv()
    c.close()


@pytest.mark.slow
def test_a_child_is_not_stopped_by_ctrl_c_meant_for_its_caller():
    """In a session of its own, ignoring SIGINT: the caller decides when it ends."""
    c = Child("from regrow.core.fast.child import serve; serve({fd}, int)", "parser")
    c.send("1")
    assert c.recv() == 1                          # started, SIGINT ignored from here
    assert os.getsid(c.process.pid) != os.getsid(0)
    os.kill(c.process.pid, signal.SIGINT)
    c.send("2")
    assert c.recv() == 2
    c.close()
    assert c.process.returncode == 0
