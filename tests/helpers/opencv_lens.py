"""OpenCV's lens model as the peer of ref_sensor::lens.

Usage: opencv_lens.py IN.json OUT.json. IN holds `k` (3x3), `dist` ([k1, k2, p1, p2, k3]),
`points` (N x 3 camera-frame points) and `pixels` (M x 2 distorted pixel positions). OUT gets
`projected` (cv2.projectPoints of the points, N x 2) and `undistorted` (cv2.undistortPointsIter
of the pixels to normalised pinhole coordinates, M x 2, iterated to convergence).
"""
import json
import sys

import cv2
import numpy as np


def main():
    data = json.load(open(sys.argv[1]))
    k = np.array(data["k"], dtype=np.float64)
    dist = np.array(data["dist"], dtype=np.float64)
    pts = np.array(data["points"], dtype=np.float64).reshape(-1, 1, 3)
    projected, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), k, dist)
    pix = np.array(data["pixels"], dtype=np.float64).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    und = cv2.undistortPointsIter(pix, k, dist, None, None, criteria)
    json.dump({"projected": projected.reshape(-1, 2).tolist(), "undistorted": und.reshape(-1, 2).tolist()},
              open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
