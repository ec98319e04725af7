"""One test per row of docs/errors.md: the exit code, a one-line message, and what stays on
disk (every file's bytes, unless the row says what changes)."""

from pathlib import Path

import pytest
from error_cases import CASES, Case, build_fixtures, prepare, run_case, snapshot

DOC = Path(__file__).resolve().parents[1] / "docs" / "errors.md"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t = tmp_path_factory.mktemp("errors")
    build_fixtures(t)
    return t


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_gets_its_exit_code_one_line_and_keeps_the_disk(
    scratch: Path, case: Case
) -> None:
    if case.needs_module is not None:
        pytest.importorskip(case.needs_module)
    procs = prepare(scratch, case)
    try:
        before = snapshot(scratch)
        rc, msg = run_case(scratch, case)
        after = snapshot(scratch)
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert rc == case.rc, msg
    assert case.match in msg
    assert "Traceback" not in msg
    if rc == 2:
        verb = str(case.argv[0])
        assert len(msg.splitlines()) == 1 and msg.startswith(f"neuroplanner {verb}: error: ")
    if case.check is None:
        assert after == before
    else:
        assert case.check(scratch)
        keep = lambda snap: {k: v for k, v in snap.items() if k.split("/")[0] not in case.touches}  # noqa: E731
        assert keep(after) == keep(before)


def test_every_row_is_in_the_docs_table_with_its_exit_code() -> None:
    rows = {
        line.split("|")[1].strip(): line.split("|")
        for line in DOC.read_text().splitlines()
        if line.startswith("| E")
    }
    assert sorted(rows) == sorted(c.id for c in CASES)
    for c in CASES:
        assert rows[c.id][5].strip() == str(c.rc), c.id
        assert c.match.replace("|", "\\|") in rows[c.id][6], c.id
