"""The one CSV reader: the fast path and the row reader agree, and every error names the row."""
import subprocess
import sys

import numpy as np
import pytest

from ubot.io import table
from ubot.io.table import TableError, read_table, write_table


def _write(tmp_path, text, name="t.csv", bom=False):
    p = tmp_path / name
    p.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    return p


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    cols = {"a": rng.normal(0, 1e3, 2000), "b": rng.uniform(-1, 1, 2000) * 1e-7, "c": np.arange(2000.0)}
    write_table(tmp_path / "x.csv", cols)
    back = read_table(tmp_path / "x.csv", required=("a", "b"))
    assert list(back) == ["a", "b", "c"] and all(np.array_equal(back[k], cols[k]) for k in cols)


def test_fast_path_equals_row_reader(tmp_path):
    text = "x, y ,phase\n1, 2.5 ,idle\n\n3,  -4e-3, learn \n,,\n5,6,run\n"
    p = _write(tmp_path, text)
    fast = read_table(p, text_columns=("phase",))
    rows = table._read_rows(text, str(p), ["x", "y", "phase"], ("phase",), TableError)
    assert list(fast["phase"]) == list(rows["phase"]) == ["idle", "learn", "run"]
    assert np.array_equal(fast["x"], rows["x"]) and np.array_equal(fast["y"], [2.5, -4e-3, 6.0])


def test_byte_order_mark_is_ignored(tmp_path):
    p = _write(tmp_path, "t,v\n0,1\n1,2\n", bom=True)
    assert list(read_table(p, required=("t",))) == ["t", "v"]


@pytest.mark.parametrize("text, message", [
    ("a,b\n1,2\n3\n", "row 3: has 1 fields, header has 2"),
    ("a,b\n1,2\n3,4,5\n", "row 3: has 3 fields, header has 2"),
    ("a,b\n1,2\n3,x\n", "row 3: column 'b' is not a number ('x')"),
    ("a,b\n1,2\n\n3,inf\n", "row 4: column 'b' is not a finite number ('inf')"),
    ("a,b\n1,nan\n", "row 2: column 'b' is not a finite number ('nan')"),
    ("a,b\n1,\n", "row 2: column 'b' is not a number ('')"),
    ("a,b,a\n1,2,3\n", "row 1: duplicate column(s) a"),
    ("a,c\n1,2\n", "row 1: missing column(s) b"),
    ("", "row 1: empty file, expected columns a,b"),
    ("a,b\n", "no data rows"),
])
def test_errors_name_the_row(tmp_path, text, message):
    p = _write(tmp_path, text)
    with pytest.raises(TableError) as e:
        read_table(p, required=("a", "b"))
    assert str(e.value) == f"{p}: {message}"


def test_not_utf8_names_the_row(tmp_path):
    p = tmp_path / "t.csv"
    p.write_bytes(b"a,b\n1,2\n3,\xff\n")
    with pytest.raises(TableError, match="row 3: not UTF-8 text"):
        read_table(p)


def test_text_columns_and_numeric_columns(tmp_path):
    p = _write(tmp_path, "t,alpha,note\n0,1,hello\n1,2,world\n")
    got = read_table(p, numeric_columns=("t", "alpha"))
    assert list(got["note"]) == ["hello", "world"] and got["alpha"].dtype == float


def test_loading_a_model_and_solving_does_not_import_scikit_learn(model_file, tmp_path):
    code = ("import sys\nfrom ubot.cli import main\n"
            f"main(['solve', {str(model_file)!r}, '--vd', '3', '4'])\n"
            "assert 'sklearn' not in sys.modules and 'matplotlib' not in sys.modules, sorted(m for m in sys.modules "
            "if m.startswith(('sklearn', 'matplotlib')))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
