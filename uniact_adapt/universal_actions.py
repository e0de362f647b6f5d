"""`uniact-adapt codes`: which universal actions a frozen extractor picks on datasets.

For every (dataset, task) group: the histogram of the HARD-mode code of each frame (the
extractor's camera and the frame's instruction), the distinct codes, the perplexity exp(H), the
most used codes, and the Jensen-Shannon divergence (natural log, so within [0, ln 2]) between
every two groups: the paper's §4.5 measure of whether one task's codes are closer across robots
than two tasks' on one robot. A group is named by the robot a dataset of ours recorded (its
`meta/uniact.json`), else by the dataset's folder.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.config import write_file_atomic, write_text_atomic
from uniact_adapt.data.reading import camera_feature, read_features, read_local_dataset
from uniact_adapt.data.recording import INFO_FILE, read_info
from uniact_adapt.extractors.codebook import NUM_CODES
from uniact_adapt.pretraining.card import codebook_usage

DEFAULT_CAMERA_KEY = "observation.images.primary"
BATCH = 64
TOP_CODES = 5


@dataclass(frozen=True)
class CodeGroup:
    dataset: str
    robot: str
    task: str
    frames: int
    codes_used: int
    perplexity: float
    top_codes: list[tuple[int, int]]  # (code, frames), most used first
    counts: list[int]  # per code, NUM_CODES entries

    @property
    def label(self) -> str:
        return f"{self.robot} / {self.task}"


def js_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """Jensen-Shannon divergence of two histograms (normalized here), natural log: 0 for equal
    distributions, ln 2 for disjoint ones."""
    p, q = np.asarray(p, dtype=float) / np.sum(p), np.asarray(q, dtype=float) / np.sum(q)
    mean = (p + q) / 2

    def kl(a: np.ndarray) -> float:
        used = a > 0
        return float(np.sum(a[used] * np.log(a[used] / mean[used])))

    return min(max(0.5 * kl(p) + 0.5 * kl(q), 0.0), math.log(2))


def _robot_of(root: Path) -> str:
    return read_info(root).robot.name if (root / INFO_FILE).is_file() else root.name


@torch.no_grad()
def dataset_code_groups(extractor, root: Path, camera_key: str = DEFAULT_CAMERA_KEY) -> list[CodeGroup]:
    """One group per task string of the dataset at `root`, in the dataset's order of first use."""
    root = Path(root)
    camera_feature(read_features(root), camera_key, root, "the extractor's camera", "pass --camera KEY")
    dataset = read_local_dataset(root, {})
    device = next(extractor.parameters()).device
    codes = np.zeros(dataset.num_frames, dtype=np.int64)
    for frames in dataset.episodes:
        for start in range(0, len(frames), BATCH):
            batch = frames[start : start + BATCH]
            images = dataset.episode_images(batch, camera_key).to(device)
            codes[batch] = extractor(images, [dataset.instructions[i] for i in batch], mode="hard").code_index.cpu().numpy()
    robot = _robot_of(root)
    groups = []
    for task in dict.fromkeys(dataset.instructions):
        chosen = codes[[i for i, instruction in enumerate(dataset.instructions) if instruction == task]]
        counts = np.bincount(chosen, minlength=NUM_CODES)
        usage = codebook_usage(chosen)
        top = [(int(c), int(counts[c])) for c in np.argsort(-counts, kind="stable")[:TOP_CODES] if counts[c] > 0]
        groups.append(CodeGroup(str(root), robot, task, usage.frames, usage.codes_used, usage.perplexity, top, counts.tolist()))
    return groups


@dataclass(frozen=True)
class CodesReport:
    groups: list[CodeGroup]
    divergence: list[list[float]]  # JS divergence, groups × groups

    def to_json(self) -> dict:
        return {
            "groups": [{k: v for k, v in asdict(g).items() if k != "counts"} | {"label": g.label} for g in self.groups],
            "js_divergence": self.divergence,
            "js_units": "nats (natural log), within [0, ln 2]",
            "counts": {g.label: g.counts for g in self.groups},
        }

    def table(self) -> str:
        lines = [f"{'group':<48} {'frames':>7} {'codes':>6} {'perplexity':>10}  most used (code: frames)"]
        for g in self.groups:
            top = ", ".join(f"{code}: {frames}" for code, frames in g.top_codes)
            lines.append(f"{g.label[:48]:<48} {g.frames:>7} {g.codes_used:>6} {g.perplexity:>10.1f}  {top}")
        lines.append("")
        lines.append("JS divergence (nats, 0 to ln 2 = 0.693):")
        for i, g in enumerate(self.groups):
            lines.append(f"  [{i}] {g.label}: " + " ".join(f"{v:.3f}" for v in self.divergence[i]))
        return "\n".join(lines)


def code_report(extractor, datasets: list[Path], camera_key: str = DEFAULT_CAMERA_KEY) -> CodesReport:
    groups = [group for root in datasets for group in dataset_code_groups(extractor, root, camera_key)]
    divergence = [[js_divergence(a.counts, b.counts) for b in groups] for a in groups]
    return CodesReport(groups, divergence)


def write_report(report: CodesReport, out: Path) -> list[Path]:
    """`codes.json` and `codes-js.png` (the divergence as a heat map) in `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "codes.json", json.dumps(report.to_json(), indent=2) + "\n")
    size = max(4.0, 0.6 * len(report.groups) + 2)
    figure, axis = plt.subplots(figsize=(size + 1.5, size))
    image = axis.imshow(np.array(report.divergence), vmin=0, vmax=math.log(2), cmap="viridis")
    labels = [g.label for g in report.groups]
    axis.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
    axis.set_yticks(range(len(labels)), labels, fontsize=7)
    figure.colorbar(image, ax=axis, label="JS divergence (nats)")
    figure.tight_layout()
    try:
        write_file_atomic(out / "codes-js.png", lambda tmp: figure.savefig(tmp, format="png", dpi=100))
    finally:
        plt.close(figure)
    return [out / "codes.json", out / "codes-js.png"]
