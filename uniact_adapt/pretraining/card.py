"""The model card of a pretraining run, and shipping the model with it into the package.

At the end of a run the card records the data mix, the training (steps, wall time, per-domain
loss), the full config and how the codebook is used on held-out frames in HARD mode (what
adaptation sees): distinct codes and the perplexity exp(H) of the code histogram — 256 for a
perfectly even use of every code, 1 for a collapsed codebook.

`ship` copies the run's extractor (trunk, codebook, vision backbone) into
`uniact_adapt/extractors/embedded/` as `uniact-mini.safetensors`, `uniact-mini.json` (config,
weights SHA-256, card: what `registry.load_embedded` verifies) and `uniact-mini.md`, and the
run's pretraining heads, one per domain, into `embedded/heads/` (as the official release ships
its LIBERO and Bridge heads): they drive the pretraining arms, and the language test runs one.
What it replaces is kept first: the shipped weights, JSON, card and heads are copied to
`embedded/previous/<first 12 hex digits of the weights' SHA-256>/` (heads trained on those weights
load only with them), and `ShipReport.restore` is the command that puts them back:
`rm -r embedded/heads && cp -r embedded/previous/<sha>/. embedded/`.
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from uniact_adapt.config import write_safetensors_atomic, write_text_atomic
from uniact_adapt.errors import UniactError
from uniact_adapt.extractors.codebook import NUM_CODES
from uniact_adapt.extractors.mini import MiniExtractor
from uniact_adapt.extractors.registry import EMBEDDED_DIR, RUN_CARD, RUN_HEADS, RUN_WEIGHTS, file_sha256, load_pretraining_run
from uniact_adapt.heads.checkpoint import METADATA_SUFFIX, WEIGHTS_SUFFIX, list_heads
from uniact_adapt.pretraining.frames import DomainFrames

CARD_JSON = RUN_CARD
CARD_MARKDOWN = "card.md"
EXTRACTOR_FILE = RUN_WEIGHTS
EMBEDDED_NAME = "uniact-mini"
EMBEDDED_SUFFIXES = (".safetensors", ".json", ".md")  # the shipped weights, their config + hash, the card
PREVIOUS_DIR = "previous"  # in the embedded folder: what each ship replaced, by weights hash (not packaged)
MAX_SHIPPED_BYTES = 50 * 1024 * 1024  # the package must stay installable offline and small
CODE_BATCH = 256


@dataclass(frozen=True)
class CodebookUsage:
    frames: int
    codes_used: int  # distinct codes chosen at least once
    perplexity: float  # exp(entropy of the code histogram)

    def to_json(self) -> dict:
        return asdict(self)


def codebook_usage(code_index: np.ndarray, num_codes: int = NUM_CODES) -> CodebookUsage:
    counts = np.bincount(np.asarray(code_index, dtype=np.int64), minlength=num_codes)
    total = int(counts.sum())
    if total == 0:
        return CodebookUsage(frames=0, codes_used=0, perplexity=0.0)
    p = counts[counts > 0] / total
    return CodebookUsage(frames=total, codes_used=int((counts > 0).sum()), perplexity=float(math.exp(-(p * np.log(p)).sum())))


@torch.no_grad()
def hard_codes(extractor: MiniExtractor, domain: DomainFrames, frames: np.ndarray) -> np.ndarray:
    """The HARD-mode code of each given frame (no augmentation, no noise)."""
    device = next(extractor.parameters()).device
    codes = [
        extractor(
            domain.images(frames[start : start + CODE_BATCH]).to(device),
            domain.instructions_of(frames[start : start + CODE_BATCH]),
            mode="hard",
        )
        .code_index.cpu()
        .numpy()
        for start in range(0, len(frames), CODE_BATCH)
    ]
    return np.concatenate(codes) if codes else np.zeros(0, dtype=np.int64)


def _number(value) -> str:
    if value is None:
        return "–"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _percent(share: float | None) -> str:
    return "–" if share is None else f"{share:.0%}"


def card_markdown(card: dict) -> str:
    """The card as a Markdown page (what `uniact-mini.md` ships)."""
    mix, training, codebook = card["data_mix"], card["training"], card["codebook"]
    lines = [
        f"# {card['name']}: model card",
        "",
        "A UniAct universal-action extractor pretrained with `uniact-adapt pretrain` "
        f"({training['steps']} steps, batch {training['batch_size']}, {training['wall_seconds'] / 3600:.2f} h of training).",
        "",
        "## Data mix",
        "",
        f"{mix['frames']} frames in {mix['episodes']} episodes; arms: {', '.join(mix['arms'])}; "
        f"interfaces: {', '.join(mix['interfaces'])}; tasks: {', '.join(mix['tasks']) or '–'}.",
        "",
        "| domain | arm | interface | sampling | frames | episodes (held out) | instructions | train loss | validation loss | codes used |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for domain in mix["domains"]:
        loss = card["loss"][domain["name"]]
        codes = codebook["per_domain"][domain["name"]]
        lines.append(
            f"| {domain['name']} | {domain['arm']} | {domain['interface']} | {domain['sampling_probability']:.3f} | {domain['frames']} "
            f"| {domain['episodes']} ({domain['held_out_episodes']}) | {len(domain['instructions'])} | {_number(loss['train'])} "
            f"| {_number(loss['validation'])} | {codes['codes_used']} |"
        )
    lines += [
        "",
        "## Codebook on held-out frames (hard mode)",
        "",
        f"{codebook['codes_used']} of {NUM_CODES} codes used on {codebook['frames']} held-out frames; "
        f"perplexity {codebook['perplexity']:.1f}.",
        "",
        "## Training",
        "",
        f"- steps: {training['steps']} (batch {training['batch_size']}, {training['epochs']:.2f} epochs of the training frames)"
        + (
            f", the first {training['goal_warmup_steps']} of them the goal warm-up (the goal term alone, on episodes' first frames)"
            if training.get("goal_warmup_steps")
            else ""
        ),
        f"- wall time: {training['wall_seconds']:.0f} s ({training['seconds_per_step'] * 1000:.0f} ms per step)",
        f"- Gumbel-softmax temperature: {training['temperature_start']} → {training['temperature_end']}",
        "",
    ]
    if "object_positions" in card:
        objects = card["object_positions"]
        error = objects["held_out_error_px"]
        lines += [
            "## Object positions (training aid, not shipped)",
            "",
            f"An MLP on the backbone's pooled token trained to say where the TCP and the task's objects are in the image "
            f"(weight {objects['weight']}); its mean error on held-out frames: {_number(error['tcp'])} px (TCP), "
            f"{_number(error['objects'])} px (objects), of a {card['config']['model']['image_size']}-pixel image.",
            "",
        ]
    if "goal_positions" in card:
        goal = card["goal_positions"]
        lines += [
            "## Goal position (training aid, not shipped)",
            "",
            f"An MLP on u* trained to say where the instruction's object is in the image (weight {goal['weight']}); "
            f"its mean error from hard codes on held-out frames: {_number(goal['held_out_error_px'])} px, "
            f"of a {card['config']['model']['image_size']}-pixel image. On the first frame of held-out episodes "
            f"(the arm at home: only the instruction tells the objects apart) it lies nearer the named object than "
            f"any other in {_percent(goal.get('first_frames_nearer_named'))} of them "
            f"(counterfactual instructions on {_number(goal.get('counterfactual_share', 0.0))} of the frames).",
            "",
        ]
    if "head_refinement" in card:
        refinement = card["head_refinement"]
        lines += [
            "## Head refinement",
            "",
            f"After pretraining, every head trained {refinement['steps']} more steps of batch {refinement['batch_size']} "
            f"(lr {refinement['lr']}) on frozen features of its domain's frames: hard codes and unaugmented views, "
            f"what a policy feeds it ({refinement['seconds']:.0f} s in all). Loss from hard codes, before and after:",
            "",
            "| domain | training frames | held-out frames |",
            "|---|---|---|",
            *(
                f"| {name} | {_number(loss['train_before'])} → {_number(loss['train_after'])} "
                f"| {_number(loss['validation_before'])} → {_number(loss['validation_after'])} |"
                for name, loss in refinement["loss"].items()
            ),
            "",
        ]
    lines += [
        "## Config",
        "",
        "The recipe, its paths relative to its own folder:",
        "",
        "```json",
        json.dumps(card["config"], indent=2),
        "```",
        "",
    ]
    return "\n".join(lines)


def write_card(folder: Path, card: dict) -> None:
    write_text_atomic(Path(folder) / CARD_JSON, json.dumps(card, indent=2) + "\n")
    write_text_atomic(Path(folder) / CARD_MARKDOWN, card_markdown(card))


@dataclass(frozen=True)
class ShipReport:
    weights: str
    weights_file_sha256: str
    megabytes: float
    codes_used: int
    perplexity: float
    heads: list[str]  # the pretraining heads shipped beside the weights
    previous: str | None  # where the model this ship replaced was kept (None: there was none)
    restore: str | None  # the shell command that puts that model back

    def to_json(self) -> dict:
        return asdict(self)


def ship(run: Path, embedded_dir: Path = EMBEDDED_DIR) -> ShipReport:
    """Publish a finished run's extractor as the embedded uniact-mini with its pretraining heads
    (heads, weights, then JSON: an interruption leaves heads or weights that do not match the JSON,
    which loading refuses, never a silent mix). The model it replaces is kept first in
    `embedded_dir/previous/<sha prefix>/`; the report's `restore` says how to put it back."""
    run = Path(run)
    weights_path = run / EXTRACTOR_FILE
    if not (weights_path.is_file() and (run / CARD_JSON).is_file()):
        raise UniactError(
            f"{run}: no finished pretraining run to ship (needs {EXTRACTOR_FILE} and {CARD_JSON}); run `uniact-adapt pretrain` first"
        )
    model = load_pretraining_run(run)  # refuses weights that do not fit the card's config
    card = json.loads((run / CARD_JSON).read_text())
    tensors = {key: value.contiguous() for key, value in model.state_dict().items()}
    heads = list_heads(run / RUN_HEADS)
    head_files = [run / RUN_HEADS / f"{name}{suffix}" for name in heads for suffix in (WEIGHTS_SUFFIX, METADATA_SUFFIX)]
    size = sum(t.numel() * t.element_size() for t in tensors.values()) + sum(path.stat().st_size for path in head_files)
    if size > MAX_SHIPPED_BYTES:
        raise UniactError(
            f"{run}: {size / 2**20:.1f} MB of weights and heads; the embedded model must stay under {MAX_SHIPPED_BYTES // 2**20} MB"
        )

    embedded_dir = Path(embedded_dir)
    embedded_dir.mkdir(parents=True, exist_ok=True)
    previous = keep_shipped(embedded_dir)
    _replace_folder(embedded_dir / RUN_HEADS, head_files)
    target = embedded_dir / f"{EMBEDDED_NAME}.safetensors"
    write_safetensors_atomic(tensors, target)
    digest = file_sha256(target)
    meta = {"name": EMBEDDED_NAME, "weights_file_sha256": digest, "config": model.config.model_dump(mode="json"), "card": card}
    write_text_atomic(embedded_dir / f"{EMBEDDED_NAME}.json", json.dumps(meta, indent=2) + "\n")
    write_text_atomic(embedded_dir / f"{EMBEDDED_NAME}.md", card_markdown(card))
    codebook = card["codebook"]
    return ShipReport(
        weights=str(target),
        weights_file_sha256=digest,
        megabytes=round(size / 2**20, 2),
        codes_used=codebook["codes_used"],
        perplexity=codebook["perplexity"],
        heads=heads,
        previous=str(previous) if previous else None,
        restore=restore_command(previous, embedded_dir) if previous else None,
    )


def restore_command(backup: Path, embedded_dir: Path) -> str:
    """The shell command that puts a model kept by `keep_shipped` back in place of the shipped one."""
    return f"rm -r {shlex.quote(str(embedded_dir / RUN_HEADS))} && cp -r {shlex.quote(f'{backup}/.')} {shlex.quote(f'{embedded_dir}/')}"


def keep_shipped(embedded_dir: Path) -> Path | None:
    """Copy the model shipped in `embedded_dir` (weights, JSON, card, heads) to
    `previous/<sha prefix>/`, whole or not at all; None where nothing is shipped there yet."""
    weights = embedded_dir / f"{EMBEDDED_NAME}.safetensors"
    if not weights.is_file():
        return None
    backup = embedded_dir / PREVIOUS_DIR / file_sha256(weights)[:12]
    backup.parent.mkdir(exist_ok=True)
    files = [path for path in (embedded_dir / f"{EMBEDDED_NAME}{suffix}" for suffix in EMBEDDED_SUFFIXES) if path.is_file()]
    heads = embedded_dir / RUN_HEADS
    head_files = [heads / f"{name}{suffix}" for name in list_heads(heads) for suffix in (WEIGHTS_SUFFIX, METADATA_SUFFIX)]
    # Copied into a staged folder, so `backup` appears (by a rename) only when complete.
    staged = Path(tempfile.mkdtemp(prefix=f".{backup.name}-", dir=backup.parent))
    _copy_into(staged, files)
    if head_files:
        (staged / RUN_HEADS).mkdir()
        _copy_into(staged / RUN_HEADS, head_files)
    _swap_in(staged, backup)
    return backup


def _replace_folder(folder: Path, files: list[Path]) -> None:
    """`folder` holding copies of `files` and nothing else, swapped in whole by renames."""
    staged = Path(tempfile.mkdtemp(prefix=f".{folder.name}-", dir=folder.parent))
    _copy_into(staged, files)
    _swap_in(staged, folder)


def _copy_into(folder: Path, files: list[Path]) -> None:
    folder.chmod(0o755)  # mkdtemp's folder is private; the package's must be readable by all
    for path in files:
        shutil.copy2(path, folder / path.name)


def _swap_in(staged: Path, folder: Path) -> None:
    """Put the finished folder `staged` in the place of `folder` by renames."""
    retired = folder.with_name(f".{folder.name}-retired")
    shutil.rmtree(retired, ignore_errors=True)
    if folder.exists():
        folder.rename(retired)
    staged.rename(folder)
    shutil.rmtree(retired, ignore_errors=True)
