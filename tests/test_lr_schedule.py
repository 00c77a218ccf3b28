"""The one-cycle learning-rate shape (act/lr_schedule.py) that the BC baseline and the joint actor share."""

import pytest

from robohorizon_nodes.act.lr_schedule import one_cycle


def test_one_cycle_rises_from_a_25th_to_the_peak_then_falls_to_a_ten_thousandth():
    lrs = [one_cycle(1e-3, 200, 0.3, u) for u in range(200)]
    assert lrs[0] == pytest.approx(1e-3 / 25)
    assert max(lrs) == pytest.approx(1e-3) and lrs.index(max(lrs)) == 60
    assert all(a <= b for a, b in zip(lrs[:60], lrs[1:61]))
    assert all(a >= b for a, b in zip(lrs[60:], lrs[61:]))
    assert one_cycle(1e-3, 200, 0.3, 200) == pytest.approx(1e-7)
    assert one_cycle(1e-3, 200, 0.3, 10_000) == pytest.approx(1e-7)


@pytest.mark.parametrize("total,warmup", [(0, 0.3), (-5, 0.3), (100, 0.0), (100, 1.0)])
def test_one_cycle_refuses_an_empty_cycle_or_a_warmup_outside_zero_one(total, warmup):
    with pytest.raises(ValueError):
        one_cycle(1e-3, total, warmup, 0)
