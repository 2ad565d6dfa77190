"""``vtol-gcs plot`` and ``analyze`` read an onboard .bin (gcs_scripts/binread.py) as they read a .tlog: the series
are the vehicle's own numbers at the rows' vehicle times."""

from __future__ import annotations

import pytest

from gcs_scripts import cli
from gcs_scripts.binread import read_bin
from gcs_scripts.logread import LogError

from .test_onboard_log import Flight

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    flight = Flight(tmp_path_factory.mktemp("bin"))
    flight.fly(6.0)
    return flight


def test_the_series_are_the_vehicles_numbers(flown) -> None:
    log = read_bin(flown.folder.file(1))
    est, truth = log["est"], log["truth"]
    assert len(est["t"]) > 150
    for t, alt in zip(est["t"], est["alt"], strict=True):
        assert alt == pytest.approx(flown.est[int(round(t * 1e6))], abs=1e-5)
    for t, alt in zip(truth["t"], truth["alt"], strict=True):
        assert alt == pytest.approx(flown.truth[int(round(t * 1e6))], abs=1e-5)
    assert log.params["ALT_KP"] == pytest.approx(flown.params["ALT_KP"])
    assert 3 in set(log["landed"]["state"])  # left the ground: the takeoff


def test_analyze_and_plot_take_a_bin(flown, tmp_path, capsys) -> None:
    path = str(flown.folder.file(1))
    assert cli.main(["analyze", path, "--target", "6"]) == 0
    assert "time to reach 6 m" in capsys.readouterr().out
    png = tmp_path / "flight.png"
    assert cli.main(["plot", path, "-o", str(png)]) == 0 and png.stat().st_size > 10_000


def test_a_file_that_is_not_a_bin_is_a_log_error(tmp_path) -> None:
    bad = tmp_path / "x.bin"
    bad.write_bytes(b"not a log" * 100)
    with pytest.raises(LogError):
        read_bin(bad)
