"""The hostile-input suite: each case is one clear error line (or the correct answer), no
traceback, under 30 s and 1 GB of peak RSS in its own process (tests/hostile/build.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hostile.build import Case, cases, judge, run_driver

CLASSES = [
    "decompression bomb",
    "forged index",
    "damaged log counts",
    "deep/huge metadata",
    "huge obstacle lists",
    "meaningless metadata",
    "URDF attachment",
    "special files as URDF",
    "out-of-range scenario values",
    "unknown keys",
]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Case, dict[str, object]]]:
    folder: Path = tmp_path_factory.mktemp("hostile")
    case_list = cases(folder / "files")
    return list(zip(case_list, run_driver(case_list, folder), strict=True))


@pytest.mark.parametrize("klass", CLASSES)
def test_hostile_inputs_are_handled(
    results: list[tuple[Case, dict[str, object]]], klass: str
) -> None:
    mine = [(c, r) for c, r in results if c.klass == klass]
    assert len(mine) >= 2
    failures = [f"{c.name}: {why}" for c, r in mine if (why := judge(c, r))]
    assert not failures, "\n".join(failures)


def test_every_case_is_in_a_class(results: list[tuple[Case, dict[str, object]]]) -> None:
    assert {c.klass for c, _ in results} == set(CLASSES)
