#!/usr/bin/env python3
"""Print the median of every criterion benchmark found under target/criterion.

Criterion's console line gives the mean's confidence interval; the tables in the READMEs
quote medians (robust to the outliers of a shared machine), which criterion stores in
each benchmark's new/estimates.json. Usage, after `cargo bench -p dmpc-benches ...`:

    python3 benches/medians.py [target/criterion] [filter]
"""

import json
import pathlib
import sys


def fmt(ns):
    if ns >= 1e6:
        return f"{ns / 1e6:.2f} ms"
    if ns >= 1e3:
        return f"{ns / 1e3:.1f} µs"
    return f"{ns:.0f} ns"


root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "target/criterion")
needle = sys.argv[2] if len(sys.argv) > 2 else ""
for est in sorted(root.glob("**/new/estimates.json")):
    name = str(est.parent.parent.relative_to(root))
    if needle not in name:
        continue
    e = json.loads(est.read_text())
    med = e["median"]
    print(
        f"{name:50s} median {fmt(med['point_estimate']):>10s}"
        f"  [{fmt(med['confidence_interval']['lower_bound'])}, {fmt(med['confidence_interval']['upper_bound'])}]"
        f"  mean {fmt(e['mean']['point_estimate'])}"
    )
