"""Hostile inputs (issue #13): over 500 generated bad run logs, models, batch CSVs,
reference CSVs, command CSVs and workbooks, fed to the commands that read them.

Each must end with one line on stderr, a non-zero exit, no traceback (an exception that
escapes ``ubot.cli.main`` fails the test), and no output file created or touched.
Every mutation is invalid by construction (the generator knows which rule it breaks), so a
case that the command accepts is a real failure, not bad luck.
"""
import json
import random

import numpy as np
import pytest

from ubot import cli

LOG_HEADER = ["t", "x", "y", "alpha", "f", "gamma", "phase"]
BAD_NUMBERS = ["", "abc", "nan", "inf", "-inf", "1e400", "--1", "1e", ".", "+-2", "0x10", "1,,2", "NaN", " "]
ABSURD = {"x": "1e300", "y": "-1e9", "alpha": "1e20", "gamma": "1e30", "f": "1e12", "t": "1e300"}


def _good_log_rows(n=40):
    rows = []
    for k in range(n):
        idle = k < 10
        rows.append([f"{k / 30:.6f}", f"{0.5 * k:.3f}", f"{0.1 * k:.3f}", "0" if idle else f"{(k % 7) * 0.9 - 3:.3f}",
                     "0" if idle else "10", "1.5708", "idle" if idle else "learn"])
    return rows


def _csv(header, rows):
    return ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)


def bad_logs(rng: random.Random, n: int):
    """Run logs that break one rule each: (label, bytes)."""
    out = []
    kinds = ["cell", "absurd", "time", "negative_f", "phase", "drop_col", "dup_col", "short_row", "long_row",
             "empty", "header_only", "binary", "not_utf8", "no_idle", "few_learn"]
    for i in range(n):
        kind = kinds[i % len(kinds)]
        header, rows = list(LOG_HEADER), _good_log_rows()
        r = rng.randrange(len(rows))
        if kind == "cell":
            c = rng.randrange(len(header) - 1)
            rows[r][c] = rng.choice(BAD_NUMBERS)
        elif kind == "absurd":
            col = rng.choice(sorted(ABSURD))
            rows[r][header.index(col)] = ABSURD[col]
        elif kind == "time":
            r = max(r, 1)
            rows[r][0] = rows[r - 1][0] if rng.random() < 0.5 else f"{float(rows[r - 1][0]) - rng.random():.6f}"
        elif kind == "negative_f":
            rows[r][4] = f"-{rng.uniform(0.1, 50):.3f}"
        elif kind == "phase":
            rows[r][6] = rng.choice(["two words", "", "9lives", "a/b", "ph@se"])
        elif kind == "drop_col":
            c = rng.randrange(len(header))
            header.pop(c)
            rows = [row[:c] + row[c + 1:] for row in rows]
        elif kind == "dup_col":
            header.append(rng.choice(LOG_HEADER))
            rows = [row + ["1"] for row in rows]
        elif kind == "short_row":
            rows[r] = rows[r][: rng.randrange(1, len(header))]
        elif kind == "long_row":
            rows[r] = rows[r] + ["1"] * rng.randrange(1, 3)
        elif kind == "no_idle":
            rows = [row[:6] + ["learn"] for row in rows]
        elif kind == "few_learn":
            rows = [row[:4] + ["0", row[5], "idle"] for row in rows]
        text = _csv(header, rows)
        data = text.encode()
        if kind == "empty":
            data = b""
        elif kind == "header_only":
            data = (",".join(header) + "\n").encode()
        elif kind == "binary":
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
            if data.decode("utf-8", "replace").startswith(",".join(LOG_HEADER)):  # pragma: no cover
                data = b"\x00" + data
        elif kind == "not_utf8":
            cut = rng.randrange(len(data))
            data = data[:cut] + b"\xff\xfe" + data[cut:]
        if rng.random() < 0.2:
            data = b"\xef\xbb\xbf" + data  # a BOM changes nothing about what is wrong
        out.append((f"log-{i}-{kind}", data))
    return out


def bad_batches(rng: random.Random, n: int, columns=("vx_des", "vy_des"), f_zero_is_bad=True):
    """Batch CSVs (two columns or more, so that a blank cell is not a blank row)."""
    out = []
    kinds = ["cell", "absurd", "missing", "short_row", "empty", "no_rows", "f_negative", "f_huge", "binary"]
    kinds += ["f_zero"] if f_zero_is_bad else []  # predict takes f = 0: the field off
    for i in range(n):
        kind = kinds[i % len(kinds)]
        header = list(columns) + (["f"] if kind.startswith("f_") and "f" not in columns else [])
        rows = [[f"{rng.uniform(-3, 3):.3f}" if c == "alpha" else "10" if c == "f" else f"{rng.uniform(-40, 40):.3f}"
                 for c in header] for _ in range(12)]
        r = rng.randrange(len(rows))
        if kind == "cell":
            rows[r][rng.randrange(len(columns))] = rng.choice(BAD_NUMBERS)
        elif kind == "absurd":
            rows[r][rng.randrange(len(columns))] = rng.choice(["1e300", "-1e6", "3e5", "1e100", "-1e9"])
        elif kind == "missing":  # the first column is required by both commands
            header[0] = rng.choice(["other", "", "vx", "alpha_rad"])
        elif kind == "short_row":
            rows[r] = rows[r][:-1]
        elif kind == "f_zero":
            rows[r][header.index("f")] = "0"
        elif kind == "f_negative":
            rows[r][header.index("f")] = "-3"
        elif kind == "f_huge":
            rows[r][header.index("f")] = "1e12"
        data = _csv(header, rows).encode()
        if kind == "empty":
            data = b""
        elif kind == "no_rows":
            data = (",".join(header) + "\n").encode()
        elif kind == "binary":
            data = bytes(rng.randrange(1, 256) for _ in range(200))
        out.append((f"batch-{i}-{kind}", data))
    return out


def bad_models(rng: random.Random, n: int, good: dict):
    out = []
    paths = [("schema",), ("version",), ("a0_hat_um",), ("drift_hat_um_s",), ("f_train_hz",), ("gamma_rad",),
             ("features",), ("axes",)]
    for i in range(n):
        kind = i % 6
        d = json.loads(json.dumps(good))
        if kind == 0:  # a key removed
            d.pop(rng.choice(paths)[0])
        elif kind == 1:  # a value of the wrong type or out of range
            key = rng.choice(["a0_hat_um", "gamma_rad", "version", "schema", "drift_hat_um_s", "f_train_hz"])
            d[key] = rng.choice(["x", None, [], {}, -1.0, 1e400 if key != "schema" else 3, [1, 2, 3]])
            if key == "gamma_rad" and isinstance(d[key], float) and d[key] == -1.0:
                d[key] = "x"
        elif kind == 2:  # inside an axis (version 1: the paper's GP; version 2: the structured GP)
            ax = d["axes"][rng.randrange(2)]
            if good["version"] == 1:
                key = rng.choice(["inputs", "dual_weights", "y_std", "kernel", "jitter"])
                ax[key] = rng.choice(["x", None, [], [[1.0]], -1.0]) if key != "y_std" else rng.choice([0.0, -1.0, "x"])
            else:
                key = rng.choice(["sqrt_weights", "mean_weights", "posterior_cov", "observation_var", "kernel"])
                ax[key] = rng.choice(["x", None, [], -1.0]) if key != "observation_var" else rng.choice([-1.0, "x", None])
        elif kind == 3:  # mismatched lengths
            ax = d["axes"][rng.randrange(2)]
            key = "dual_weights" if good["version"] == 1 else "mean_weights"
            ax[key] = ax[key][: rng.randrange(len(ax[key]))]
        text = json.dumps(d)
        if kind == 4:  # truncated JSON
            text = text[: rng.randrange(1, len(text) - 1)]
        elif kind == 5:  # not JSON at all
            text = rng.choice(["", "nan", "[1, 2]", "{", "\x00\x01", "true", '"model"'])
        out.append((f"model-{i}-{kind}", text.encode()))
    return out


def bad_references(rng: random.Random, n: int):
    out = []
    for i in range(n):
        kind = i % 5
        header = ["t_s", "x_um", "y_um"]
        rows = [[f"{k * 0.5:g}", f"{k:g}", f"{-k:g}"] for k in range(8)]
        r = rng.randrange(1, len(rows))
        if kind == 0:
            rows[r][0] = rows[r - 1][0]
        elif kind == 1:
            rows[r][rng.randrange(3)] = rng.choice(BAD_NUMBERS)
        elif kind == 2:
            header[rng.randrange(3)] = "q"
        elif kind == 3:
            rows = rows[:1]
        elif kind == 4:
            rows[r][rng.randrange(1, 3)] = "1e300"
        out.append((f"ref-{i}-{kind}", _csv(header, rows).encode()))
    return out


def bad_commands(rng: random.Random, n: int):
    out = []
    for i in range(n):
        header = ["t", "alpha", "f", "gamma"]
        rows = [[f"{k * 0.1:g}", "0.5", "10", "1.57"] for k in range(5)]
        if i % 2:
            header[rng.randrange(4)] = "zz"
        else:
            rows[rng.randrange(5)][rng.randrange(4)] = rng.choice(BAD_NUMBERS[:8])
        out.append((f"cmd-{i}", _csv(header, rows).encode()))
    return out


def bad_workbooks(rng: random.Random, n: int, tmp_path):
    import pandas as pd

    out = []
    for i in range(n):
        kind = i % 8
        p = tmp_path / f"wb-{i}.xlsx"
        m = 25
        field = pd.DataFrame({"Frame": range(m), "Alpha": np.zeros(m), "Gamma": np.full(m, 1.57),
                              "Rolling Frequency": np.full(m, 10.0)})
        robot = pd.DataFrame({"Frame": range(m), "Times": np.full(m, 0.04), "Pos X": np.arange(m) * 3.0,
                              "Pos Y": np.zeros(m), "Vel X": np.full(m, 5.0), "Vel Y": np.zeros(m)})
        sheets = {"Magnetic Field Actions": field, "Robot 1": robot}
        if kind == 0:
            sheets.pop("Magnetic Field Actions")
        elif kind == 1:
            sheets.pop("Robot 1")
        elif kind == 2:
            robot["Pos X"] = robot["Pos X"].astype(object)
            robot.loc[rng.randrange(m), "Pos X"] = "oops"
        elif kind == 3:
            field["Rolling Frequency"] = -abs(rng.uniform(1, 20))
        elif kind == 4:
            sheets["Robot 1"] = robot.drop(columns=["Pos Y"])
        elif kind == 5:
            sheets["Robot 1"] = robot.iloc[:0]
        if kind == 6:
            p.write_bytes(bytes(rng.randrange(256) for _ in range(300)))
        elif kind == 7:
            p.write_bytes(b"PK\x03\x04" + bytes(rng.randrange(256) for _ in range(300)))  # a broken zip
        else:
            with pd.ExcelWriter(p) as xw:
                for name, df in sheets.items():
                    df.to_excel(xw, sheet_name=name, index=False)
        out.append((f"wb-{i}-{kind}", p))
    return out


@pytest.fixture(scope="module")
def cases(tmp_path_factory, model_file):
    rng = random.Random(13)
    d = tmp_path_factory.mktemp("fuzz")
    good_model = json.loads(model_file.read_text())
    items = []

    def put(name, data):
        p = d / f"{name}.csv"
        p.write_bytes(data)
        return p

    for name, data in bad_logs(rng, 240):
        p = put(name, data)
        items.append((name, ["train", p, "-o", "{out}.json"]))
        if name.endswith(("cell", "absurd", "drop_col", "binary")):
            items.append((name + "-fit", ["report-fit", p]))
    for name, data in bad_batches(rng, 100):
        items.append((name, ["solve", model_file, "--batch", put(name, data), "-o", "{out}.csv"]))
    for name, data in bad_batches(rng, 40, columns=("alpha", "f"), f_zero_is_bad=False):
        name = "p" + name
        items.append((name, ["predict", model_file, "--batch", put(name, data), "-o", "{out}.csv"]))
    for name, data in bad_models(rng, 90, good_model):
        p = d / f"{name}.json"
        p.write_bytes(data)
        items.append((name, ["solve", p, "--vd", "3", "4"]))
    for name, data in bad_references(rng, 40):
        items.append((name, ["run", "follow", "--twin", "--path", put(name, data), "--out", "{out}"]))
    for name, data in bad_commands(rng, 20):
        items.append((name, ["track", d / "no-video-needed.avi", "--commands", put(name, data), "-o", "{out}.csv"]))
    for name, p in bad_workbooks(rng, 24, d):
        items.append((name, ["import-xlsx", p, "-o", "{out}.csv"]))
    return d, items


def test_there_are_over_500_cases(cases):
    assert len(cases[1]) >= 500


@pytest.mark.slow
def test_every_bad_input_gives_one_line_and_writes_nothing(cases, capsys):
    d, items = cases
    failures = []
    for name, argv in items:
        out = d / "out" / name
        out.parent.mkdir(exist_ok=True)
        before = sorted(p.name for p in d.iterdir())
        args = [str(a).replace("{out}", str(out)) for a in argv]
        try:
            code = cli.main(args)
        except SystemExit as e:  # argparse: also one line
            code = e.code
        o, err = capsys.readouterr()
        lines = err.strip().splitlines()
        wrote = [p.name for p in (d / "out").iterdir()]
        if not (code not in (0, None) and len(lines) == 1 and "error" in lines[0] and "Traceback" not in err
                and not wrote and sorted(p.name for p in d.iterdir()) == before):
            failures.append((name, code, lines[:3], wrote))
        for p in (d / "out").iterdir():
            p.unlink() if p.is_file() else None
    assert failures == [], failures[:10]
