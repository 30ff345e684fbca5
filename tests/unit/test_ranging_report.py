"""make ranging's held-up line (tools/ranging.py held_up): each held-up frame against the
median of the frames without it at the same true distance, beside those frames' own spread."""

from person_following.tools.ranging import HELD_UP, Row, held_up

HELD, PLAIN = next(iter(HELD_UP.items()))


def row(name: str, true_m: float, distance_m: float) -> Row:
    return Row(true_m, 100.0 * (distance_m / true_m - 1.0), "learned_width", True, name, distance_m)


def test_held_up_frames_are_read_against_the_plain_frames_at_their_own_distance():
    rows = [row(PLAIN, 1.5, d) for d in (1.47, 1.50, 1.53)]
    rows += [row(PLAIN, 3.0, d) for d in (2.9, 3.0, 3.1)]
    rows += [row(HELD, 1.5, d) for d in (1.44, 1.515)]
    rows += [row(HELD, 3.0, 2.85)]
    line = held_up(rows)
    assert "3 frames move the distance by median -4.0 %" in line
    assert "-5.0 % at the nearest, +1.0 % at the farthest" in line
    assert "the 6 frames without it lie -3.3 to +3.3 % from the same medians" in line


def test_no_held_up_frames_or_no_plain_ones_give_no_line():
    assert held_up([row(PLAIN, 1.5, 1.5)]) is None
    assert held_up([row(HELD, 1.5, 1.5)]) is None
