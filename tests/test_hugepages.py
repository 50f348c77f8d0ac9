"""core/hugepages.py: numpy's huge-page advice is turned off exactly where the kernel compacts
memory synchronously for madvised pages, and an explicit user setting is left alone."""

import pytest

from flatbundle.core import hugepages


@pytest.mark.parametrize("text, stalls", [
    ("always defer defer+madvise [madvise] never\n", True),
    ("always defer [defer+madvise] madvise never\n", True),
    ("[always] defer defer+madvise madvise never\n", False),
    ("always [defer] defer+madvise madvise never\n", False),
    ("always defer defer+madvise madvise [never]\n", False),
    ("", False),
])
def test_the_defrag_modes_that_stall(tmp_path, text, stalls):
    f = tmp_path / "defrag"
    f.write_text(text)
    assert hugepages.stalling_defrag(str(f)) is stalls


def test_a_missing_sysfs_file_is_no_stall(tmp_path):
    assert hugepages.stalling_defrag(str(tmp_path / "absent")) is False


def test_advice_is_off_where_it_stalls_and_the_users_setting_wins(monkeypatch, tmp_path):
    setter = hugepages._setter()
    before = setter(True)  # returns the previous state
    try:
        f = tmp_path / "defrag"
        f.write_text("always defer defer+madvise [madvise] never\n")
        monkeypatch.setattr(hugepages, "_DEFRAG", str(f))
        monkeypatch.setattr(hugepages.sys, "platform", "linux")
        monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
        assert hugepages.avoid_compaction_stalls() is True
        assert setter(True) is False  # it was off
        monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
        assert hugepages.avoid_compaction_stalls() is False
        assert setter(True) is True  # left on
        f.write_text("[always] defer defer+madvise madvise never\n")
        monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE")
        assert hugepages.avoid_compaction_stalls() is False
        assert setter(True) is True
    finally:
        setter(before)
