"""Progress of long fits: events to a callback, lines on standard error, silence by default."""

import subprocess
import sys

import pytest

import taylorid as ti


@pytest.fixture(scope="module")
def record(duffing_record):
    return duffing_record


def test_a_fit_reports_each_stage_of_each_candidate_then_the_winner(record):
    u, y = record
    events = []
    model = ti.TaylorIOModel(n_states=2, degrees=(1, 3), max_iter=5).fit(
        u, y, progress=events.append
    )
    kinds = [e["what"] for e in events]
    assert kinds[-1] == "done" and events[-1]["chosen"] == model.diagnostics_["selection"]["chosen"]
    assert "order" in kinds
    stages = [e for e in events if e["what"] == "stage"]
    refined = {e["candidate"] for e in events if e["what"] == "candidate"}
    assert {"linear", "taylor"} <= refined
    assert all(
        e["candidate"] and e["stage"] <= e["stages"] and e["iterations"] >= 0 for e in stages
    )
    times = [e["elapsed"] for e in events]
    assert times == sorted(times) and times[-1] > 0
    first = next(i for i, e in enumerate(events) if e.get("candidate") == "taylor")
    assert events[first]["what"] == "stage"  # a candidate's stages come before its result


def test_a_fit_is_silent_unless_asked_and_prints_lines_when_asked(record, capsys):
    u, y = record
    ti.TaylorIOModel(n_states=1, degrees=(1,), max_iter=2).fit(u, y)
    assert capsys.readouterr().err == ""
    ti.TaylorIOModel(n_states=1, degrees=(1,), max_iter=2).fit(u, y, progress=True)
    err = capsys.readouterr().err.splitlines()
    assert any("linear: stage 1 of" in ln for ln in err) and err[-1].split("] ")[1].startswith(
        "chosen: "
    )
    with pytest.raises(TypeError, match="progress must be True, False, None or a callable"):
        ti.TaylorIOModel(n_states=1, degrees=(1,), max_iter=2).fit(u, y, progress="loud")


def test_the_command_line_prints_a_line_a_stage_unless_quiet(record, tmp_path):
    u, y = record
    data = tmp_path / "d.csv"
    data.write_text(
        "u,y\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(u, y, strict=True))
    )
    args = [
        "fit",
        data,
        "-u",
        "u",
        "-y",
        "y",
        "--dt",
        0.1,
        "--states",
        1,
        "--degrees",
        1,
        "--max-iter",
        2,
        "-o",
        tmp_path / "m.json",
    ]
    loud = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert loud.returncode == 0, loud.stderr
    lines = loud.stderr.splitlines()
    assert any("stage 1 of" in ln for ln in lines) and any("chosen: " in ln for ln in lines)
    quiet = subprocess.run(
        [sys.executable, "-m", "taylorid.cli", "--quiet", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert quiet.returncode == 0 and "stage 1 of" not in quiet.stderr


def test_an_order_event_names_its_states_in_words():
    """A short record's order scan fits one state too: the line says "1 state"."""
    from taylorid.utils._progress import describe

    one, two = ({"what": "order", "n_states": n, "block_rows": 10} for n in (1, 2))
    assert describe(one) == "order: 1 state (subspace block rows 10)"
    assert describe(two) == "order: 2 states (subspace block rows 10)"
