"""Validates a dataset's JSON files against docs/schemas/ (JSON Schema 2020-12, jsonschema).

Usage: check_schemas.py SCHEMA_DIR DATASET_DIR. Checks manifest.json and, for every
trajectory the manifest lists, trajectory.json, rig.json, intrinsics.json and (when present)
ground_truth.json and conditions.json. Prints one line per file and exits 1 naming every violation.
"""
import json
import os
import sys

import jsonschema


def main():
    schemas, dataset = sys.argv[1], sys.argv[2]
    load = lambda p: json.load(open(p))
    check = {
        name: jsonschema.Draft202012Validator(load(os.path.join(schemas, f"{name}.schema.json")))
        for name in ["manifest", "trajectory", "rig", "intrinsics", "ground_truth", "conditions"]
    }
    for validator in check.values():
        jsonschema.Draft202012Validator.check_schema(validator.schema)
    files = [("manifest", os.path.join(dataset, "manifest.json"))]
    manifest = load(files[0][1])
    for traj in manifest["trajectories"]:
        for name in ["trajectory", "rig", "intrinsics", "ground_truth", "conditions"]:
            path = os.path.join(dataset, traj, f"{name}.json")
            if name not in ("ground_truth", "conditions") or os.path.exists(path):
                files.append((name, path))
    bad = 0
    for name, path in files:
        errors = sorted(check[name].iter_errors(load(path)), key=lambda e: list(e.path))
        for e in errors:
            print(f"{path}: {'/'.join(map(str, e.path))}: {e.message}")
        bad += len(errors)
        if not errors:
            print(f"{path}: valid {name}")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
