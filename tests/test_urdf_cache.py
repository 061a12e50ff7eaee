"""The cache of passed URDF checks (hdc_pin.urdf_cache)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import PAPER_SCENARIO, PLANAR_URDF

from hdc_pin.compose import check_urdf
from hdc_pin.exceptions import ModelError
from hdc_pin.urdf_cache import cache_folder, checked_urdf

TEXT = PLANAR_URDF.read_text()
NAN_MASS = TEXT.replace('<mass value="2.0"/>', '<mass value="nan"/>', 1)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HDC_PIN_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "urdf-checks"


def test_a_passed_check_is_recorded_and_read_back(cache):
    first = checked_urdf(TEXT, "planar")
    assert first == check_urdf(TEXT, "planar")
    (record,) = cache.iterdir()
    assert json.loads(record.read_text())["root_link"] == first.root_link
    assert checked_urdf(TEXT, "planar") == first
    assert checked_urdf(TEXT + " ", "planar") == first and len(list(cache.iterdir())) == 2  # another text, another record


def test_a_second_command_does_not_import_yourdfpy(cache):
    """What the cache is for: start-up. A fresh process that has the record builds the model without yourdfpy."""
    script = (
        "import sys\n"
        "from hdc_pin.problem import Problem\n"
        f"p = Problem.from_scenario({str(PAPER_SCENARIO)!r})\n"
        "print(p.arm.n, 'yourdfpy' in sys.modules)\n"
    )

    def run() -> list[str]:
        return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()

    assert run() == ["3", "True"]  # first time: checked with yourdfpy, recorded
    assert run() == ["3", "False"]  # then: from the record


def test_a_bad_urdf_is_never_recorded(cache):
    for _ in range(2):
        with pytest.raises(ModelError, match="link 'link1' has mass nan kg"):
            checked_urdf(NAN_MASS, "bad")
    assert not cache.exists() or not list(cache.iterdir())


def test_a_broken_record_is_checked_again_and_rewritten(cache):
    checked_urdf(TEXT, "planar")
    (record,) = cache.iterdir()
    record.write_text('{"root_link": ')
    assert checked_urdf(TEXT, "planar") == check_urdf(TEXT, "planar")
    assert json.loads(record.read_text())["movable_joints"]


def test_the_cache_can_be_off_or_unwritable(tmp_path, monkeypatch):
    monkeypatch.setenv("HDC_PIN_CACHE_DIR", "off")
    assert cache_folder() is None
    assert checked_urdf(TEXT, "planar") == check_urdf(TEXT, "planar")
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("HDC_PIN_CACHE_DIR", str(blocker))  # a file where the folder would be
    assert checked_urdf(TEXT, "planar") == check_urdf(TEXT, "planar")


def test_the_default_folder_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("HDC_PIN_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_folder() == tmp_path / "hdc-pin" / "urdf-checks"
