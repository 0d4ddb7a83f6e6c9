#!/usr/bin/env python3
"""Draws slices of the built-in phantom (docs/phantom-slices.png) so one can see its anatomy.

    pip install numpy nibabel matplotlib
    cargo run --release -- phantom --out /tmp/phantom.nii.gz --labels /tmp/labels.nii.gz --json > /tmp/phantom.json
    python3 scripts/phantom_slices.py /tmp/phantom.nii.gz /tmp/labels.nii.gz /tmp/phantom.json docs/phantom-slices.png
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import nibabel as nib
import numpy as np

ct_path, labels_path, meta_path, out = sys.argv[1:5]
ct = nib.load(ct_path)
hu = np.asarray(ct.dataobj, dtype=np.float32)
labels = np.asarray(nib.load(labels_path).dataobj)
meta = json.load(open(meta_path))
origin = np.array(meta["origin_mm"])
spacing = np.array(meta["spacing_mm"])


def index(p):
    return np.round((np.array(p) - origin) / spacing).astype(int)


vein = index(meta["landmarks"]["vein_target"])
site = index(meta["landmarks"]["insertion_site"])
fig, axes = plt.subplots(2, 2, figsize=(12, 10))
views = [
    ("sagittal through the vein target (x = %.0f mm)" % meta["landmarks"]["vein_target"][0],
     hu[vein[0], :, :].T, labels[vein[0], :, :].T, "y (mm, posterior →)", "z (mm, superior ↑)", 1, 2),
    ("axial through the vein target (z = %.0f mm)" % meta["landmarks"]["vein_target"][2],
     hu[:, :, vein[2]].T, labels[:, :, vein[2]].T, "x (mm, patient left →)", "y (mm, posterior ↓)", 0, 1),
]
for row, (title, img, lab, xl, yl, a, b) in enumerate(views):
    extent = [origin[a], origin[a] + spacing[a] * img.shape[1], origin[b], origin[b] + spacing[b] * img.shape[0]]
    axes[row, 0].imshow(img, cmap="gray", vmin=-400, vmax=600, origin="lower", extent=extent)
    axes[row, 0].set_title("CT (HU, window −400…600): " + title, fontsize=9)
    axes[row, 1].imshow(lab, cmap="tab10", vmin=0, vmax=9, origin="lower", extent=extent, interpolation="nearest")
    axes[row, 1].set_title("labels: " + title, fontsize=9)
    for ax in axes[row]:
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
names = sorted(meta["label_values"].items(), key=lambda kv: kv[1])
handles = [plt.Rectangle((0, 0), 1, 1, color=plt.cm.tab10(v / 9)) for _, v in names]
fig.legend(handles, [n for n, _ in names], loc="lower center", ncol=9, fontsize=9)
fig.tight_layout(rect=[0, 0.04, 1, 1])
fig.savefig(out, dpi=90)
print("wrote", out)
