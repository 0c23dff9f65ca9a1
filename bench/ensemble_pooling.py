"""How RoRD's ensemble rule splits the kept matches between ReF and RoRD-style.

For every query of the given yaw angles, against its true reference (the same image_index),
computes each network's mutual nearest neighbours on the features `ref-dataset eval` cached,
pools their cosine similarities, cuts at the median (RoRD's keep-the-most-similar-half rule)
and reports how many of the kept matches are ReF's. Used for docs/training.md.

    python bench/ensemble_pooling.py results/default   # needs numpy
"""
import glob
import json
import struct
import sys

import numpy as np

CAMS = {0: "cam0_yaw0", 15: "cam1_yaw15", 30: "cam2_yaw30", 45: "cam3_yaw45",
        60: "cam4_yaw60", 75: "cam5_yaw75", 90: "cam6_yaw90", 180: "cam7_yaw180"}


def load(path):
    raw = open(path, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    meta = json.loads(header["__metadata__"]["ref_features"])
    t = header["descriptors"]
    lo, hi = t["data_offsets"]
    desc = np.frombuffer(raw[8 + n + lo:8 + n + hi], dtype=np.float32).reshape(t["shape"])
    return meta["fingerprint"], meta["image"], desc


def mnn_similarities(a, b):
    s = a @ b.T
    i = s.argmax(1)
    j = s.argmax(0)
    k = np.where(j[i] == np.arange(len(a)))[0]
    return s[k, i[k]]


def main(results):
    ens = json.load(open(f"{results}/ensemble/recall.json"))
    # the features the ensemble was scored with: the cache may also hold older weights' ones
    fingerprints = {e["method"]: e["fingerprint"] for e in ens["extractors"]}
    feats = {}
    for method in ("ref", "rord-style"):
        for path in glob.glob(f"{results}/cache/{method}/*/*.safetensors"):
            fingerprint, image, desc = load(path)
            if fingerprint == fingerprints[method]:
                feats[(method, image)] = desc
    print("| yaw | mutual matches ReF / RoRD-style | median cosine ReF / RoRD-style | kept half from ReF |")
    print("|---|---|---|---|")
    for yaw, cam in CAMS.items():
        rows = []
        for q in ens["retrievals"]:
            if q["yaw_deg"] != yaw:
                continue
            qn = f"yellow/cam0_yaw0/{q['query_index']:05d}.png"
            rn = f"brown/{cam}/{q['query_index']:05d}.png"
            a = mnn_similarities(feats[("ref", qn)], feats[("ref", rn)])
            b = mnn_similarities(feats[("rord-style", qn)], feats[("rord-style", rn)])
            cut = np.median(np.concatenate([a, b]))
            ka, kb = (a >= cut).sum(), (b >= cut).sum()
            rows.append((len(a), len(b), np.median(a), np.median(b), ka / (ka + kb)))
        if rows:
            m = np.array(rows).mean(0)
            print(f"| {yaw}° | {m[0]:,.0f} / {m[1]:,.0f} | {m[2]:.3f} / {m[3]:.3f} | {100 * m[4]:.0f} % |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results/default")
