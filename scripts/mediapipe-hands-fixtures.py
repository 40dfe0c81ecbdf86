#!/usr/bin/env python3
"""Writes crates/hands/tests/fixtures/zidane_mediapipe.json: what Python mediapipe 0.10.21
mp.solutions.hands reports on crops of ultralytics' zidane.jpg. A dev script, run by hand:

    python3 scripts/mediapipe-hands-fixtures.py

It creates .cache/mediapipe-venv (pip install mediapipe==0.10.21) and re-runs itself there,
fetches the photo with `pip download ultralytics==8.4.190 --no-deps` into .cache/pip-ultralytics
(the photo is AGPL-3.0: it is never committed, only the landmarks are).

Set-up shared with the Rust parity test (crates/hands/tests/parity.rs), which reads the crop
boxes from the JSON: base crop x 720..1200, y 200..680 (480x480, around the pointing hand;
both full and lite models detect it), tracked frames shifted by (+8, +4) and (+16, +8), and the
base crop with the hand region (x 180..480, y 120..360 of the crop) masked to black, where
mediapipe finds no hand; and (full model) ten crops drifting by (+2, +1) px, where tracking
meets palm detection's duplicate ROI and the association that removes it.

mediapipe is fed the pixels Rust's `image` crate decodes (crates/hands/examples/decode_png.rs,
run with cargo): libjpeg-turbo (cv2) and zune-jpeg differ by up to 4 levels on this JPEG, which
alone moves landmarks by ~0.6 px; the test is about the hand pipeline, not the JPEG decoder.
"""
import hashlib
import json
import os
import subprocess
import sys
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CACHE = os.path.join(ROOT, ".cache")
VENV = os.path.join(CACHE, "mediapipe-venv")
OUT = os.path.join(ROOT, "crates", "hands", "tests", "fixtures", "zidane_mediapipe.json")
ULTRALYTICS = "ultralytics==8.4.190"
PHOTO_SHA256 = "16d73869e3267a7d4ed00de8e860833bd1657c1b252e94c0c348277adc7b6edb"
CROPS = [[720, 200, 480, 480], [728, 204, 480, 480], [736, 208, 480, 480]]
MASK = [180, 120, 300, 240]
# Ten frames drifting by (+2, +1) px: from frame 6 on, palm detection adds a second ROI on the
# same hand (IoU with the tracked ROI <= 0.5), and the next frame's association drops it again.
DRIFT = [[720 + 2 * i, 200 + i, 480, 480] for i in range(10)]  # x, y, w, h inside the base crop, filled with 0


def in_venv():
    return os.path.realpath(sys.prefix) == os.path.realpath(VENV)


def ensure_venv():
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
    subprocess.check_call([py, "-m", "pip", "install", "--quiet", "mediapipe==0.10.21"])
    os.execv(py, [py, os.path.abspath(__file__)] + sys.argv[1:])


def photo_path():
    """zidane.jpg from the ultralytics wheel, as the Rust test fetches it."""
    out = os.path.join(CACHE, "zidane.jpg")
    if not os.path.exists(out):
        wheels = os.path.join(CACHE, "pip-ultralytics")
        subprocess.check_call([sys.executable, "-m", "pip", "download", "--quiet", ULTRALYTICS,
                               "--no-deps", "-d", wheels])
        wheel = [f for f in os.listdir(wheels) if f.startswith("ultralytics-8.4.190")][0]
        with zipfile.ZipFile(os.path.join(wheels, wheel)) as z:
            data = z.read("ultralytics/assets/zidane.jpg")
        with open(out + ".tmp", "wb") as f:
            f.write(data)
        os.replace(out + ".tmp", out)
    digest = hashlib.sha256(open(out, "rb").read()).hexdigest()
    assert digest == PHOTO_SHA256, f"{out}: sha256 {digest}, expected {PHOTO_SHA256}"
    return out


def rust_decoded(photo):
    """The photo as egopat3d decodes it, written losslessly as PNG by the decode_png example."""
    out = os.path.join(CACHE, "zidane-rust-decoded.png")
    subprocess.check_call(["cargo", "run", "--release", "--quiet", "-p", "egopat3d-hands", "--example",
                           "decode_png", "--", photo, out], cwd=ROOT)
    return out


def hands_of(result):
    hands = []
    for lm, world, cls in zip(result.multi_hand_landmarks or [], result.multi_hand_world_landmarks or [],
                              result.multi_handedness or []):
        c = cls.classification[0]
        hands.append({
            "landmarks": [[p.x, p.y, p.z] for p in lm.landmark],
            "world_landmarks": [[p.x, p.y, p.z] for p in world.landmark],
            "handedness": c.label,
            "score": c.score,
        })
    return hands


def main():
    import cv2
    import mediapipe as mp

    rgb = cv2.cvtColor(cv2.imread(rust_decoded(photo_path())), cv2.COLOR_BGR2RGB)

    def crop(box, mask=None):
        x, y, w, h = box
        c = rgb[y:y + h, x:x + w].copy()
        if mask:
            mx, my, mw, mh = mask
            c[my:my + mh, mx:mx + mw] = 0
        return c

    cases = []
    for complexity in (1, 0):
        name = "full" if complexity == 1 else "lite"
        runs = [
            ("static_" + name, True, [(CROPS[0], None)]),
            ("tracked_" + name, False, [(b, None) for b in CROPS]),
            ("masked_" + name, True, [(CROPS[0], MASK)]),
        ]
        if complexity == 1:
            runs.append(("drift_" + name, False, [(b, None) for b in DRIFT]))
        for case, static, frames in runs:
            with mp.solutions.hands.Hands(static_image_mode=static, max_num_hands=2, model_complexity=complexity,
                                          min_detection_confidence=0.5, min_tracking_confidence=0.5) as hands:
                out = [{"crop": box, "mask": mask, "hands": hands_of(hands.process(crop(box, mask)))}
                       for box, mask in frames]
            cases.append({"name": case, "static_image_mode": static, "model_complexity": complexity,
                          "frames": out})
            print(case, [[(h["handedness"], round(h["score"], 4)) for h in f["hands"]] for f in out])

    doc = {
        "source": {"wheel": ULTRALYTICS, "member": "ultralytics/assets/zidane.jpg", "sha256": PHOTO_SHA256,
                   "decoded_by": "image crate (crates/hands/examples/decode_png.rs)"},
        "mediapipe": mp.__version__,
        "cases": cases,
    }
    with open(OUT + ".tmp", "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(OUT + ".tmp", OUT)
    print("wrote", OUT)


if __name__ == "__main__":
    if in_venv():
        main()
    else:
        ensure_venv()
