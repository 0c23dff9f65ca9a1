"""Recall@1 per angle with 95 % intervals, one row per (preset, method), from the results of
bench/conditions_recall.sh.

Usage: conditions_table.py RESULTS_DIR PRESET... (prints Markdown).
"""
import json
import os
import sys


def main():
    root, presets = sys.argv[1], sys.argv[2:]
    header = None
    rows = []
    for p in presets:
        d = os.path.join(root, p)
        if not os.path.isdir(d):
            continue
        for method in sorted(os.listdir(d)):
            path = os.path.join(d, method, "recall.json")
            if not os.path.exists(path):
                continue
            r = json.load(open(path))
            cells = []
            labels = []
            for row in r["rows"]:
                labels.append(row["label"])
                v = row["recall_at"]["1"]
                ci = row.get("recall_at_ci95", {}).get("1")
                cells.append(f"{v:.1f} [{ci['lo']:.0f}, {ci['hi']:.0f}]" if ci else f"{v:.1f}")
            within = next((row for row in r["rows"] if row["label"] == "mean"), None)
            w10 = within.get("recall_within_m", {}).get("10", {}).get("1") if within else None
            header = header or labels
            rows.append(f"| {p} | {r.get('method', method)} | " + " | ".join(cells)
                        + (f" | {w10:.1f} |" if w10 is not None else " | |"))
    if header is None:
        print("no results")
        return
    print("| conditions | method | " + " | ".join(f"{h}°" if h[0].isdigit() else h for h in header)
          + " | mean R@1 within 10 m |")
    print("|---|---|" + "---:|" * (len(header) + 1))
    print("\n".join(rows))


if __name__ == "__main__":
    main()
