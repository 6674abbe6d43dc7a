"""The one config comparison behind every "cannot resume" message."""

from genexplore.core.config import MISSING, Difference, config_differences, resume_refused


def test_differences_by_path_with_missing_keys_and_lists():
    stored = {"a": 1, "b": {"c": [1, 2], "d": "x"}, "gone": 0}
    wanted = {"a": 1, "b": {"c": [1, 3], "d": "x"}, "new": 5}
    diffs = config_differences(stored, wanted)
    assert diffs == [Difference("b.c[1]", 2, 3), Difference("gone", 0, MISSING), Difference("new", MISSING, 5)]
    assert str(diffs[1]) == "gone: stored 0, asked (missing)"
    assert config_differences({"x": [1, 2]}, {"x": [1, 2, 3]}) == [Difference("x", [1, 2], [1, 2, 3])]
    assert config_differences(stored, dict(stored)) == []


def test_resume_refused_is_one_line_with_the_first_differences():
    diffs = [Difference(f"k{i}", i, i + 1) for i in range(6)]
    msg = resume_refused("the experiment in out/", diffs, "use the same options")
    assert msg.startswith("cannot resume the experiment in out/: it was made with a different config (k0: stored 0")
    assert "k3: stored 3, asked 4; and 2 more); use the same options" in msg and "\n" not in msg
