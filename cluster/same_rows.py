"""Exit 0 when two per-frame CSVs hold the same rows, timing columns aside; else print the first difference.

    python3 cluster/same_rows.py A.csv B.csv

Rows are compared by their (method, mode, video, object, frame) key, every column but the per-stage times
(`ms_*`) as the text the files hold: the poses are written in the shortest form that reads back to the same
number, so equal text is equal poses, bit for bit.
"""

import csv
import sys

KEY = ("method", "mode", "video", "object", "frame")


def rows(path):
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        cols = [c for c in r.fieldnames or [] if not c.startswith("ms_")]
        out = {}
        for row in r:
            k = tuple(row[c] for c in KEY)
            if k in out:
                sys.exit(f"{path}: a second row for {k}")
            out[k] = {c: row[c] for c in cols}
        return cols, out


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    (ca, a), (cb, b) = rows(sys.argv[1]), rows(sys.argv[2])
    if ca != cb:
        sys.exit(f"the columns differ: {ca} vs {cb}")
    if a.keys() != b.keys():
        only_a, only_b = sorted(a.keys() - b.keys()), sorted(b.keys() - a.keys())
        sys.exit(f"the rows differ: {len(only_a)} only in {sys.argv[1]} (e.g. {only_a[:1]}), "
                 f"{len(only_b)} only in {sys.argv[2]} (e.g. {only_b[:1]})")
    for k in sorted(a):
        for c in ca:
            if a[k][c] != b[k][c]:
                sys.exit(f"{k}: column {c} differs: {a[k][c]!r} vs {b[k][c]!r}")
    print(f"same rows: {len(a)} rows, {len(ca)} columns compared (timing columns aside)")


if __name__ == "__main__":
    main()
