"""A data file is read once: its columns and the digest a model file records come from the
same bytes, in every built-in format; a reader registered by path costs one more read."""

import hashlib
import json

import numpy as np
import pytest
import scipy.io

import taylorid
from taylorid.files._readers import read_table, register_reader


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _files(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.normal(size=(300, 3))
    out = {}
    lines = "\n".join(",".join(repr(float(v)) for v in r) for r in a)
    out["plain.csv"] = ("t,u,y\n" + lines + "\n").encode()
    out["bom-crlf.csv"] = ("\ufefft,u,y\r\n" + lines.replace("\n", "\r\n") + "\r\n").encode()
    out["tabs.tsv"] = ("t\tu\ty\n" + lines.replace(",", "\t") + "\n").encode()
    out["spaces.txt"] = (lines.replace(",", " ") + "\n").encode()
    out["dates.csv"] = b"t,y\n2026-01-01T00:00:00,1.5\n2026-01-01T00:00:02,2.5\n"  # careful pass
    paths = {}
    for name, raw in out.items():
        paths[name] = tmp_path / name
        paths[name].write_bytes(raw)
    paths["m.mat"] = tmp_path / "m.mat"
    scipy.io.savemat(paths["m.mat"], {"u": a[:, 0], "y": a[:, 1]})
    paths["a.npz"] = tmp_path / "a.npz"
    np.savez(paths["a.npz"], u=a[:, 0], y=a[:, 1])
    import pyarrow as pa
    import pyarrow.parquet as pq

    paths["p.parquet"] = tmp_path / "p.parquet"
    pq.write_table(pa.table({"u": a[:, 0], "y": a[:, 1]}), paths["p.parquet"])
    return paths


def test_the_digest_is_of_the_bytes_the_table_was_read_from(tmp_path, monkeypatch):
    paths = _files(tmp_path)
    monkeypatch.setattr("taylorid.files._readers.file_sha256", _no_second_read)
    for name, path in paths.items():
        tab = read_table(path)
        assert tab.sha256 == _sha(path), name
        assert tab.digest() == _sha(path), name
    tab = read_table(paths["dates.csv"])
    np.testing.assert_array_equal(tab.data[:, 0], [0.0, 2.0])


def _no_second_read(path):
    raise AssertionError(f"{path} was read a second time for its digest")


def test_a_reader_registered_by_path_gets_its_digest_from_one_more_read(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("u,y\n1,2\n3,4\n")
    from taylorid.files import _readers

    try:
        register_reader(".csv", lambda p: _readers._read_text(p), replace=True)
        tab = read_table(path)
        assert tab.sha256 is None and tab.digest() == _sha(path)
    finally:
        _readers.unregister_reader(".csv")
    assert _readers._READERS.is_builtin(".csv")


@pytest.mark.parametrize("kind", ["state", "io"])
def test_fit_records_the_digest_without_reading_the_file_again(kind, tmp_path, monkeypatch):
    from taylorid.cli import main

    rng = np.random.default_rng(1)
    t = np.arange(600) * 0.01
    u = rng.normal(size=600)
    y = np.convolve(u, [0.5, 0.3, 0.1])[:600]
    data = tmp_path / "log.csv"
    rows = np.column_stack([t, u, y]).tolist()
    data.write_text("t,u,y\n" + "\n".join(",".join(map(repr, r)) for r in rows) + "\n")
    out = tmp_path / "m.json"
    argv = ["taylorid", "fit", str(data), "-o", str(out), "-t", "t", "-u", "u"]
    if kind == "state":
        argv += ["-x", "y", "--degrees", "1"]
    else:
        argv += ["-y", "y", "--states", "2", "--max-iter", "3"]
    monkeypatch.setattr("taylorid.files._safe.file_sha256", _no_second_read)
    monkeypatch.setattr("sys.argv", argv)
    main()
    doc = json.loads(out.read_text())
    assert doc["provenance"]["data_sha256"] == _sha(data)
    assert taylorid.load_model(out) is not None
