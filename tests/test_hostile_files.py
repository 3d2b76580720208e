"""Careless and hostile files: safe writes, strict readers, and a fuzz of the CSV reader."""

import datetime as dt
import os
import stat

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from taylorid import DataError, SamplingWarning, TaylorModel
from taylorid.files._readers import read_table
from taylorid.files._safe import (
    OutputError,
    atomic_write_text,
    check_output_dir,
    check_readable,
    file_sha256,
)


# ------------------------------------------------------------------ safe writes
def test_write_refuses_the_input_file_and_leaves_it_intact(tmp_path):
    src = tmp_path / "log.csv"
    src.write_text("t,x\n0,1\n")
    with pytest.raises(OutputError, match="it is the input file"):
        atomic_write_text(src, "model", inputs=[src])
    link = tmp_path / "alias.csv"
    link.symlink_to(src)
    with pytest.raises(OutputError, match="it is the input file"):
        atomic_write_text(link, "model", inputs=[src])  # the same file under another name
    assert src.read_text() == "t,x\n0,1\n"


def test_write_refuses_what_is_not_a_regular_file(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for target, kind in ((fifo, "FIFO"), (tmp_path, "folder"), ("/dev/null", "character device")):
        with pytest.raises(OutputError, match=kind):
            atomic_write_text(target, "x")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)  # still the device, even as root
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    with pytest.raises(OutputError, match="empty"):
        atomic_write_text("", "x")
    with pytest.raises(OutputError, match="does not exist"):
        atomic_write_text(tmp_path / "no" / "such" / "m.json", "x")


def test_write_refuses_write_protected_files(tmp_path):
    p = tmp_path / "keep.json"
    p.write_text("old")
    p.chmod(0o444)
    with pytest.raises(OutputError, match="write-protected"):
        atomic_write_text(p, "new")
    assert p.read_text() == "old"


def test_write_keeps_an_existing_mode_and_creates_by_the_umask(tmp_path):
    p = tmp_path / "shared.html"
    p.write_text("old")
    p.chmod(0o640)
    atomic_write_text(p, "new")
    assert stat.S_IMODE(p.stat().st_mode) == 0o640 and p.read_text() == "new"
    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "new.html", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.html").stat().st_mode) == 0o640  # 0o666 & ~0o027
    atomic_write_text(tmp_path / "default.html", "x")
    assert stat.S_IMODE((tmp_path / "default.html").stat().st_mode) == 0o666 & ~old


def test_write_through_a_link_replaces_the_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def test_output_folder_must_be_a_folder(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output_dir(f)
    assert check_output_dir(tmp_path / "a" / "b").is_dir()


# ------------------------------------------------------------------ safe reads
def test_reads_only_regular_files_of_bounded_size(tmp_path):
    fifo = tmp_path / "data.csv"
    os.mkfifo(fifo)  # opening it would block for ever
    with pytest.raises(DataError, match="FIFO"):
        read_table(fifo)
    zero = tmp_path / "zero.csv"
    zero.symlink_to("/dev/zero")  # would read until memory runs out
    with pytest.raises(DataError, match="character device"):
        read_table(zero)
    big = tmp_path / "big.csv"
    big.write_text("t,x\n" + "0,1\n" * 1000)
    with pytest.raises(DataError, match="MiB"):
        read_table(big, max_bytes=100)
    with pytest.raises(DataError, match="not a regular file"):
        file_sha256(fifo)
    with pytest.raises(FileNotFoundError, match="not found"):
        check_readable(tmp_path / "missing.csv")


# -------------------------------------------------------------- strict readers
def _csv(tmp_path, text, name="d.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("t,x\n0,1\n1,2,3\n", "line 3 has 3 fields, the header 2"),
        ("t,x\n0,1,9\n1,2,3\n", "line 2 has 3 fields, the header 2"),
        ("t,x\n0,1\n1\n", "line 3 has 1 fields"),
        ("t,x\n0,1_000\n1,2\n", "'1_000' in column 'x'.*line 2.*no '_' digit separators"),
        ("t,x\n0,0x10\n", "'0x10'"),
        ("t,x\n0,abc\n", "non-numeric value 'abc' in column 'x'"),
        ("", "empty"),
        ("t,x\n", "no data rows"),
    ],
)
def test_text_reader_is_strict(tmp_path, text, needle):
    with pytest.raises(DataError, match=needle):
        read_table(_csv(tmp_path, text))


def test_binary_garbage_is_refused_with_one_line(tmp_path):
    p = tmp_path / "d.csv"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    with pytest.raises(DataError, match="not UTF-8 text|not a text file"):
        read_table(p)


@pytest.mark.parametrize(
    ("blob", "where"),
    [
        (b"t,x\n0,1\n1,2\n2,\xc2", r"line 4, byte 3 \(unexpected end of data\)"),
        # a line longer than the pieces the locator reads, a character cut between two
        (b"t,x\n0,1\n" + b"9" * 65_535 + b"\xe2\x82\xac\xff\n", r"line 3, byte 65539 \(invalid"),
        (b"\xef\xbb\xbft,\xffx\n0,1\n", r"line 1, byte 6 \(invalid start byte\)"),  # BOM counted
    ],
)
def test_bad_utf8_names_the_line_and_byte(tmp_path, blob, where):
    p = tmp_path / "d.csv"
    p.write_bytes(blob)
    with pytest.raises(DataError, match=r"d.csv is not UTF-8 text: " + where):
        read_table(p)


def test_duplicate_and_blank_names_are_refused_when_used(tmp_path):
    tab = read_table(_csv(tmp_path, "t,x,,x\n0,1,2,3\n1,4,5,6\n"))
    assert tab.names == ["t", "x", "", "x"]  # the blank name keeps its place: no shifted indices
    with pytest.raises(DataError, match="'x' appears 2 times .indices 1, 3.; give the column"):
        tab.columns(["x"])
    np.testing.assert_array_equal(tab.columns(["2"])[0][:, 0], [2, 5])  # by index: fine
    assert tab.columns([2])[1] == ["col2"]
    with pytest.raises(DataError, match="blank column name"):
        tab.columns([""])
    np.testing.assert_array_equal(tab.columns(["t"])[0][:, 0], [0, 1])


def test_trailing_separator_columns_are_dropped(tmp_path):
    tab = read_table(_csv(tmp_path, "t,x,\n0,1,\n1,2,\n"))
    assert tab.names == ["t", "x"] and tab.data.shape == (2, 2)
    tab = read_table(_csv(tmp_path, "0\t1\t\n1\t2\t\n", "n.tsv"))  # no header, trailing tab
    assert tab.data.shape == (2, 2)


def test_datetime_columns_become_seconds_since_the_first_row(tmp_path):
    text = "when,x\n2024-03-01T12:00:00,1\n2024-03-01T12:00:00.5,2\n2024-03-01 12:00:01.25,3\n"
    tab = read_table(_csv(tmp_path, text))
    np.testing.assert_allclose(tab.columns(["when"])[0][:, 0], [0.0, 0.5, 1.25])
    mixed = "when,x\n2024-03-01T12:00:00,1\n2024-03-01T12:00:01+00:00,2\n"
    with pytest.raises(DataError, match="time zone"):
        read_table(_csv(tmp_path, mixed, "m.csv"))
    half = "when,x\n0.0,1\n2024-03-01T12:00:01,2\n"  # numbers, then a date: refused, not mixed
    with pytest.raises(DataError, match="non-numeric value '2024-03-01T12:00:01'"):
        read_table(_csv(tmp_path, half, "h.csv"))


def test_datetime_parquet_and_npz_columns_become_seconds(tmp_path):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    t0 = dt.datetime(2024, 3, 1, 12)
    stamps = [t0 + dt.timedelta(milliseconds=250 * k) for k in range(4)]
    pq.write_table(pa.table({"when": stamps, "x": [1.0, 2, 3, 4]}), tmp_path / "a.parquet")
    tab = read_table(tmp_path / "a.parquet")
    np.testing.assert_allclose(tab.columns(["when"])[0][:, 0], [0, 0.25, 0.5, 0.75])
    np.savez(tmp_path / "a.npz", when=np.array(stamps, dtype="datetime64[ms]"), x=np.arange(4.0))
    np.testing.assert_allclose(read_table(tmp_path / "a.npz").data[:, 0], [0, 0.25, 0.5, 0.75])


@pytest.mark.parametrize(
    "content",
    [b"", b"MATLAB 5.0 MAT-file" + b"\x00" * 20, b"just some text\n", None],
    ids=["empty", "truncated header", "text", "truncated real file"],
)
def test_broken_mat_files_are_refused_with_one_line(tmp_path, content):
    p = tmp_path / "bad.mat"
    if content is None:
        scipy.io.savemat(p, {"x": np.arange(1000.0)})
        p.write_bytes(p.read_bytes()[:300])
    else:
        p.write_bytes(content)
    with pytest.raises(DataError, match=r"bad.mat is not a readable MATLAB"):
        read_table(p)


def test_broken_npz_and_parquet_are_refused(tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(DataError, match="not a readable .npz"):
        read_table(tmp_path / "bad.npz")
    pytest.importorskip("pyarrow")
    (tmp_path / "bad.parquet").write_bytes(b"PAR1 garbage")
    with pytest.raises(DataError, match="not a readable Parquet"):
        read_table(tmp_path / "bad.parquet")


# ------------------------------------------------------------------ time axis
def test_quantised_and_non_uniform_time_warn():
    x = np.sin(np.linspace(0, 6, 600))[:, None]
    t_true = np.arange(600) * 0.0015
    t_quant = np.round(t_true, 3)  # a millisecond clock at 1.5 ms sampling: steps of 1 and 2 ms
    with pytest.warns(
        SamplingWarning, match="quantised: its steps take only the values 0.001, 0.002"
    ):
        TaylorModel(degrees=(1,)).fit(x, t=t_quant)
    rng = np.random.default_rng(0)
    t_jit = np.cumsum(0.01 * (1 + 0.2 * rng.random(600)))
    with pytest.warns(SamplingWarning, match="not uniformly sampled"):
        TaylorModel(degrees=(1,)).fit(x, t=t_jit)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", SamplingWarning)
        TaylorModel(degrees=(1,)).fit(x, t=t_true)  # uniform: silent


# ------------------------------------------------------------------- fuzzing
_cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.text(alphabet="0123456789.eE+-_ xnaif,;\t\"'\r", max_size=8),
    st.just(""),
)
_lines = st.lists(st.lists(_cells, min_size=0, max_size=5), min_size=0, max_size=6)


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(header=st.lists(st.text(max_size=6), max_size=5), rows=_lines, sep=st.sampled_from(",;\t "))
def test_fuzzed_csv_gives_a_table_or_a_data_error(tmp_path, header, rows, sep):
    text = sep.join(header) + "\n" + "\n".join(sep.join(r) for r in rows)
    p = tmp_path / "fuzz.csv"
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        tab = read_table(p)
    except DataError:
        return  # refused with our own error: fine
    assert tab.data.dtype == np.float64 and tab.data.ndim == 2
    assert tab.data.shape[1] == len(tab.names)


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(blob=st.binary(max_size=400), suffix=st.sampled_from([".csv", ".mat", ".npz", ".tsv"]))
@example(blob=b"\x01\n\xc2", suffix=".csv")  # valid first line, then a cut UTF-8 sequence
def test_fuzzed_bytes_give_a_table_or_a_data_error(tmp_path, blob, suffix):
    p = tmp_path / f"fuzz{suffix}"
    p.write_bytes(blob)
    try:
        read_table(p)
    except DataError:
        pass
