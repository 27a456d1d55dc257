"""`regrow up`'s progress lines: a sweep's variants, whose names differ only at the end,
stay apart."""

from regrow.progress import variant_lines


def test_long_variant_names_are_not_cut():
    names = ["uniform", "adaptive R_pref=0.5", "adaptive R_pref=0.9"]
    runs = [{"variant": v, "iteration": 5, "iterations": 10, "state": "running"}
            for v in names]
    lines = variant_lines(runs, names)
    assert [line.split("[")[0].strip() for line in lines] == names
    assert len({line.index("[") for line in lines}) == 1  # the bars line up
    assert all("50.0%" in line and "1 running" in line for line in lines)
