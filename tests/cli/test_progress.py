"""`regrow up`'s progress lines: a sweep's variants, whose names differ only at the end,
stay apart."""

import pytest

from regrow.progress import variant_lines


def test_long_variant_names_are_not_cut():
    names = ["uniform", "adaptive R_pref=0.5", "adaptive R_pref=0.9"]
    runs = [{"variant": v, "iteration": 5, "iterations": 10, "state": "running"}
            for v in names]
    lines = variant_lines(runs, names)
    assert [line.split("[")[0].strip() for line in lines] == names
    assert len({line.index("[") for line in lines}) == 1  # the bars line up
    assert all("50.0%" in line and "1 running" in line for line in lines)


def test_up_keeps_its_workers_on_the_server_s_other_experiments_until_they_are_done(
        monkeypatch, capsys):
    """An experiment submitted beside `regrow up`'s own is not left queued when the own one
    ends: the workers go on until the other's runs are done."""
    from regrow import up

    polls = iter([3, 2, 1, 0])
    monkeypatch.setattr(up, "_others_to_do", lambda client, exp_id: next(polls))
    monkeypatch.setattr(up.time, "sleep", lambda s: None)

    class Workers:
        def poll(self):
            return None

    class Interrupts:
        seen = False

    up._serve_the_rest(object(), 1, Workers(), Interrupts())
    out = capsys.readouterr().out
    assert "3 runs of other experiments on this server are still to do" in out
    assert "the server's other experiments are done too" in out
    with pytest.raises(StopIteration):   # it polled until none was left
        next(polls)
