"""station.params.ParamDownload: what a lossy link lost is asked again, by index, a bounded number of times."""

from __future__ import annotations

import pytest

from station.link.codec import Encoder, Parser, dialect
from station.params import ParamDownload
from station.validation import ValidationError

NAMES = ["TELEM_HZ", "WD_TIMEOUT", "VT_V_MAX", "AV_K", "EST_FIX_TMO"]


def _value(robot: int, index: int, count: int = len(NAMES)):
    d = dialect()
    msg = d.MAVLink_param_value_message(NAMES[index].encode(), float(index), d.MAV_PARAM_TYPE_REAL32, count, index)
    return Parser().feed(Encoder(robot, 1).encode(msg))[0]  # as it arrives: parsed from its bytes


def test_missing_entries_are_asked_again_by_index_until_all_arrived() -> None:
    dl = ParamDownload(2, retry_s=0.5, rounds=3)
    [first] = dl.start(10.0)
    assert first.get_type() == "PARAM_REQUEST_LIST" and first.target_system == 2
    for i in (0, 2, 4):  # 1 and 3 were lost
        assert dl.take(_value(2, i), 10.1)
    assert not dl.take(_value(3, 1), 10.1)  # another robot's answer is not ours
    assert dl.due(10.3) == []  # answers may still be coming
    again = dl.due(10.7)
    assert [(m.get_type(), m.param_index, m.target_system) for m in again] == [("PARAM_REQUEST_READ", 1, 2),
                                                                              ("PARAM_REQUEST_READ", 3, 2)]
    assert dl.missing == [1, 3] and not dl.done
    dl.take(_value(2, 1), 10.8)
    dl.take(_value(2, 3), 10.8)
    assert dl.done and dl.missing == [] and dl.due(20.0) == []
    assert dl.values == {name: float(i) for i, name in enumerate(NAMES)} and dl.retries == 1


def test_a_robot_that_never_answers_is_asked_for_the_list_again_a_bounded_number_of_times() -> None:
    dl = ParamDownload(1, retry_s=1.0, rounds=2)
    dl.start(0.0)
    sent = [m.get_type() for t in (0.5, 1.0, 2.0, 3.0, 4.0, 5.0) for m in dl.due(t)]
    assert sent == ["PARAM_REQUEST_LIST", "PARAM_REQUEST_LIST"] and dl.retries == 2 and not dl.done


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValidationError, match="retry_s must be > 0 s"):
        ParamDownload(1, retry_s=0.0)
