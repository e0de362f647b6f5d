"""The pretraining recipe (`uniact-adapt pretrain --config CONFIG`): data mix, model, optimization.

A YAML file; relative paths in it are relative to the file itself, so a recipe and its data can
move together. Example (the shipped recipe is `configs/pretrain/uniact-mini.yaml`):

    out: ../../runs/pretrain/uniact-mini        # checkpoints, curves, card, pretraining heads
    frame_dir: ../../runs/pretrain-frames       # decoded frame stores, reusable across runs
    domains:                                    # one (arm, control interface) pair each
      - name: panda_rel_eef
        arm: panda
        interface: rel_eef
        datasets: [../../runs/pretrain-data/panda_rel_eef/lift, ../../runs/pretrain-data/panda_rel_eef/push]
      - {name: z1_abs_joint, arm: z1, interface: abs_joint, datasets: [../../runs/pretrain-data/z1_abs_joint/lift], weight: 2.0}
    model: {image_size: 96}                     # MiniConfig
    steps: 14000
    batch_size: 64

A recipe may start from another one: `base: ../uniact-mini.yaml` takes every field of that
recipe (its paths still relative to its own file) and the fields written beside `base` replace
the base's whole, e.g. an experiment that changes only `out` and one setting.
"""

from __future__ import annotations

import os
from pathlib import Path

import pydantic

from uniact_adapt.config import StrictModel, load_yaml, parse_model
from uniact_adapt.data.features import CAMERA_KEY_PREFIX
from uniact_adapt.data.normalization import ModeField
from uniact_adapt.errors import ConfigError
from uniact_adapt.extractors.mini import MiniConfig
from uniact_adapt.heads.config import ExecutionMode, HeadConfig, MLPHeadConfig
from uniact_adapt.interfaces import interface_names
from uniact_adapt.training.augment import CropSettings
from uniact_adapt.training.optimizer import OptimizerSettings

# Domain names become head names (heads/checkpoint.py) and column names of the curves.
DOMAIN_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"
# The extractor's camera: the workspace's primary one, as a pretraining head's head.json says.
PRIMARY_CAMERA = HeadConfig.model_fields["extractor_camera"].default


def _resolve(path: Path, info: pydantic.ValidationInfo) -> Path:
    """A relative path is relative to the config file (the validation context's `base`)."""
    base = (info.context or {}).get("base")
    return path if path.is_absolute() or base is None else (Path(base) / path).resolve()


class FixedDataset(StrictModel):
    """A dataset `tools/make_pretrain_data.py` collects at a fixed size rather than as a share of
    the recipe's frames: `episodes` expert episodes of `task` from seed `seed` on."""

    task: str = pydantic.Field(min_length=1)
    episodes: pydantic.PositiveInt
    seed: pydantic.NonNegativeInt
    # How far each camera moves (m, per axis) from episode to episode; unset, the data tool's own
    # jitter. 0.01 is what `collect --randomize` gives a new robot's demos.
    camera_jitter: float | None = pydantic.Field(None, ge=0.0, le=0.05)


class DomainConfig(StrictModel):
    """One pretraining domain: a robot arm driven through one control interface, with its own
    MLP head and its own action normalization."""

    name: str = pydantic.Field(pattern=DOMAIN_NAME_PATTERN)
    arm: str = pydantic.Field(min_length=1)
    interface: str
    # LeRobot v3 dataset folders (from `uniact-adapt collect`, e.g. one per task), all with this
    # arm, interface and action layout; they are read as one.
    datasets: list[Path] = pydantic.Field(min_length=1)
    # How the data tool collects datasets (by folder name) that are not one task's share of the
    # recipe's frames, each folder otherwise being named after its task. Training ignores it.
    fixed_datasets: dict[str, FixedDataset] = {}
    # Relative sampling weight: each step trains on one domain, drawn with probability weight / sum.
    weight: pydantic.PositiveFloat = 1.0
    # Action chunk the head predicts: the current action and chunk_length - 1 future ones; unset in
    # a recipe, the recipe's chunk_length.
    chunk_length: pydantic.PositiveInt = 4
    # The extractor's camera, also the vision backbone's first view.
    camera_key: str = "observation.images.primary"
    # More cameras the vision backbone encodes for the head, besides camera_key (unset in a domain:
    # the recipe's extra_camera_keys); each `observation.images.<camera>`, the head then reading
    # that workspace camera. The extractor and the object and goal terms read camera_key alone.
    extra_camera_keys: list[str] = []
    action_key: str = "action"
    # The arm's state (joints, then gripper opening), read only when the recipe sets use_proprio.
    proprio_key: str = "observation.state"
    # Where the TCP and the task's objects are in the camera's image (`collect` records it), read
    # only when the recipe sets object_loss_weight or goal_loss_weight.
    pixels_key: str = "observation.pixels.primary"

    @pydantic.field_validator("interface")
    @classmethod
    def _known_interface(cls, name: str) -> str:
        if name not in interface_names():
            raise ValueError(f"allowed: {', '.join(interface_names())}")
        return name

    @pydantic.field_validator("extra_camera_keys")
    @classmethod
    def _camera_keys_name_cameras(cls, keys: list[str], info: pydantic.ValidationInfo) -> list[str]:
        for key in keys:
            if not key.startswith(CAMERA_KEY_PREFIX) or key == CAMERA_KEY_PREFIX:
                raise ValueError(f"{key!r} is not a camera key: allowed are {CAMERA_KEY_PREFIX}<camera>")
        repeated = sorted({k for k in keys if keys.count(k) > 1 or k == info.data.get("camera_key")})
        if repeated:
            raise ValueError(f"{repeated[0]!r} is listed twice (camera_key is the backbone's first view already)")
        return keys

    @property
    def backbone_cameras(self) -> list[str]:
        """The backbone's views as workspace camera names, the extractor's camera first."""
        return [PRIMARY_CAMERA, *(key.removeprefix(CAMERA_KEY_PREFIX) for key in self.extra_camera_keys)]

    @pydantic.field_validator("datasets")
    @classmethod
    def _relative_to_config(cls, paths: list[Path], info: pydantic.ValidationInfo) -> list[Path]:
        return [_resolve(path, info) for path in paths]

    @pydantic.field_validator("fixed_datasets")
    @classmethod
    def _fixed_datasets_are_listed(cls, fixed: dict, info: pydantic.ValidationInfo) -> dict:
        listed = {path.name for path in info.data.get("datasets", [])}
        unknown = sorted(set(fixed) - listed)
        if unknown:
            raise ValueError(f"{unknown[0]!r} is not the folder name of one of the domain's datasets ({', '.join(sorted(listed))})")
        return fixed


class HeadRefinement(OptimizerSettings):
    """Recipe `head_refinement` (pretraining/refinement.py): `steps` of batch `batch_size` for
    every domain's head on frozen features. The defaults are those of a new robot's MLP head
    (`uniact-adapt train`)."""

    steps: pydantic.PositiveInt = 5_000
    batch_size: pydantic.PositiveInt = 128
    lr: pydantic.PositiveFloat = 3e-4


class PretrainConfig(OptimizerSettings, CropSettings):
    """A pretraining recipe. Most likely changed: `domains` (the data mix and its weights), `steps`,
    `batch_size` and `lr`. The defaults are the paper's scheme, every addition to it off (the
    shipped recipe turns several on). The crops are those of `augment`."""

    # The run: resumable state, curves, extractor weights, pretraining heads, model card.
    out: Path
    # Decoded frame stores (frames.py), shared by every run that reads the same datasets.
    frame_dir: Path
    domains: list[DomainConfig] = pydantic.Field(min_length=1)
    model: MiniConfig = MiniConfig()
    # Every domain's MLP head (official: one hidden layer of 112).
    head: MLPHeadConfig = MLPHeadConfig()
    # The action chunk of every domain that does not set its own (official: 4).
    chunk_length: pydantic.PositiveInt = 4
    # The backbone's cameras besides each domain's camera_key, for every domain that does not set
    # its own (DomainConfig.extra_camera_keys; official pretraining data has wrist views too).
    extra_camera_keys: list[str] = []
    # How `eval` and `Policy` execute a pretraining head's chunks (HeadConfig.execution; unset: replan).
    execution: ExecutionMode | None = None
    # Heads also read the domain's proprio (not in the paper). The arm's pose is then an input, so
    # what the backbone must add is where the objects are; without it, most of an absolute
    # action's variance is the arm's own pose, which the image shows.
    use_proprio: bool = False
    # Std (rad or m) of Gaussian noise on the training proprio, as `train --proprio-noise`.
    proprio_noise: pydantic.NonNegativeFloat = 0.0
    steps: pydantic.PositiveInt = 11_000
    batch_size: pydantic.PositiveInt = 64
    lr: pydantic.PositiveFloat = 5e-4
    # Gumbel-softmax temperature, linear from start to end over the run (official: 2.0 → 0.5).
    temperature_start: pydantic.PositiveFloat = 2.0
    temperature_end: pydantic.PositiveFloat = 0.5
    # Weight of the codebook usage term (extractors/codebook.py: codebook_usage_penalty) added to
    # the action loss; not in the paper. Without it the first few hundred steps put nearly every
    # frame on 3-9 codes (measured on this recipe), and hard codes then carry little information.
    codebook_usage_weight: pydantic.NonNegativeFloat = 0.02
    # Weight of the object-position term (not in the paper; 0 turns it off): a small MLP on the
    # backbone's pooled token predicts where the arm's TCP and the task's objects are in the
    # (augmented) image, objects sorted left to right. The pooled token is what a new robot's
    # MLP head reads, and from a frozen backbone it must say where the objects are.
    object_loss_weight: pydantic.NonNegativeFloat = 0.0
    # Weight of the goal-position term (not in the paper; 0 turns it off): a small MLP on u* predicts
    # where the instruction's object is in the (augmented) image: the task's first object, which
    # every task spawns first (the cube to lift, pick, push or stack). The heads' other inputs are
    # language-free, so only u* can tell them which object the instruction names.
    goal_loss_weight: pydantic.NonNegativeFloat = 0.0
    # Share of each batch's frames that the goal term also sees with a counterfactual instruction
    # naming another cube in view (of those a task can name: `Task.nameable_cubes`), whose place
    # is then the goal (pretraining/counterfactuals.py): without it the goal MLP learns the
    # training scenes and not the colour words. Costs one more extractor pass over those frames; 0 turns it off. With
    # it, a resumed run is exact only at one thread (at two, identical runs differ in the 7th digit).
    goal_counterfactual_share: float = pydantic.Field(0.0, ge=0.0, le=1.0)
    # Steps of a goal-position warm-up run before the `steps` of pretraining (0: none): the goal term
    # alone (no head, no usage term, no augmentation), on the first `goal_warmup_frames` frames of
    # every training episode, where the arm is still at home and only the colour word says which
    # cube is meant; `goal_counterfactual_share` of the rows get a counterfactual instruction in
    # place of the recorded one. Its own temperature schedule (start to end over these steps).
    # Through the codebook the colour word is learnt only after a plateau of a few thousand such
    # steps (benchmarks/grounding_probe.py), which the full recipe's mixed batches do not get past.
    goal_warmup_steps: pydantic.NonNegativeInt = 0
    goal_warmup_frames: pydantic.PositiveInt = 8
    # After the steps above, every head trained further on frozen features of its domain's frames:
    # hard u* and unaugmented views, what a policy feeds it (pretraining/refinement.py; unset: none).
    head_refinement: HeadRefinement | None = None
    # Huber threshold on normalized actions (official: 0.1).
    huber_delta: pydantic.PositiveFloat = 0.1
    normalization: ModeField = "mean_std"
    # The official image augmentation (random resized crop, colour jitter; training/augment.py) on training batches.
    augment: bool = True
    # Whole episodes of every domain kept out of training, for validation and the codebook card.
    held_out_fraction: float = pydantic.Field(0.05, ge=0.0, lt=0.5)
    # Held-out frames per domain scored at each validation (evenly spaced; the card uses all).
    validation_frames: pydantic.PositiveInt = 512
    log_every: pydantic.PositiveInt = 50
    validate_every: pydantic.PositiveInt = 1000
    checkpoint_every: pydantic.PositiveInt = 500
    seed: int = 0

    @pydantic.field_validator("out", "frame_dir")
    @classmethod
    def _relative_to_config(cls, path: Path, info: pydantic.ValidationInfo) -> Path:
        return _resolve(path, info)

    @pydantic.field_validator("domains")
    @classmethod
    def _unique_names(cls, domains: list[DomainConfig]) -> list[DomainConfig]:
        names = [d.name for d in domains]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"domain name {repeated[0]!r} is used twice")
        return domains

    @pydantic.model_validator(mode="before")
    @classmethod
    def _domains_get_the_recipes_defaults(cls, data):
        defaults = {key: data[key] for key in ("chunk_length", "extra_camera_keys") if isinstance(data, dict) and key in data}
        if defaults and isinstance(data.get("domains"), list):
            data = {**data, "domains": [{**defaults, **d} if isinstance(d, dict) else d for d in data["domains"]]}
        return data

    @property
    def reads_pixels(self) -> bool:
        """Whether training reads the recorded object pixels (for the object or goal term)."""
        return self.object_loss_weight > 0 or self.goal_loss_weight > 0

    @pydantic.model_validator(mode="after")
    def _counterfactuals_need_the_goal_term(self) -> PretrainConfig:
        if self.goal_counterfactual_share > 0 and self.goal_loss_weight == 0:
            raise ValueError("goal_counterfactual_share trains the goal-position term: set goal_loss_weight > 0 too")
        if self.goal_warmup_steps > 0 and self.goal_counterfactual_share == 0:
            raise ValueError(
                "goal_warmup_steps trains the goal term on first frames, which only counterfactual instructions "
                "make about the colour word: set goal_counterfactual_share > 0 too"
            )
        return self

    def resume_relevant(self) -> dict:
        """What a resumed run must share with the saved one: everything that changes the result
        (logging and checkpoint intervals, where outputs and frame stores live, and the head
        refinement after training, which keeps its own record, may change)."""
        unchanging = {key: True for key in ("log_every", "validate_every", "checkpoint_every", "out", "frame_dir", "head_refinement")}
        return self.model_dump(mode="json", exclude={**unchanging, "domains": {"__all__": {"fixed_datasets"}}})

    def as_written(self, base: Path) -> dict:
        """The recipe as JSON with its paths relative to `base` (the recipe's folder), as a model card shows it:
        no machine-specific absolute paths in a shipped card."""
        data = self.model_dump(mode="json")
        data["out"], data["frame_dir"] = os.path.relpath(self.out, base), os.path.relpath(self.frame_dir, base)
        for written, domain in zip(data["domains"], self.domains):
            written["datasets"] = [os.path.relpath(path, base) for path in domain.datasets]
        return data


def load_pretrain_config(path: Path) -> PretrainConfig:
    """Load and validate a recipe; errors name the file and the field."""
    path = Path(path)
    return parse_model(PretrainConfig, _recipe_fields(path), str(path), context={"base": path.resolve().parent})


def _recipe_fields(path: Path, inheriting: tuple[Path, ...] = ()) -> object:
    """A recipe file's fields over those of the recipe its `base` names (relative to the file), if
    any. The base's relative paths are made absolute first, so they keep pointing where the base
    meant them to."""
    path = Path(path).resolve()
    data = load_yaml(path)
    if not isinstance(data, dict) or "base" not in data:
        return data
    base = data.pop("base")
    if not isinstance(base, str):
        raise ConfigError(str(path), "base", f"must be the path of another recipe, got {base!r}")
    base_path = (path.parent / base).resolve()
    if base_path in (*inheriting, path):
        raise ConfigError(str(path), "base", f"{base} inherits from this recipe again (a loop)")
    base_fields = _recipe_fields(base_path, (*inheriting, path))
    if not isinstance(base_fields, dict):
        raise ConfigError(str(base_path), "", "a recipe must be a mapping of fields")
    return {**_paths_made_absolute(base_fields, base_path.parent), **data}


def _paths_made_absolute(fields: dict, folder: Path) -> dict:
    def absolute(value):
        return os.path.normpath(folder / value) if isinstance(value, str) else value

    fields = {key: absolute(value) if key in ("out", "frame_dir") else value for key, value in fields.items()}
    if isinstance(fields.get("domains"), list):
        fields["domains"] = [
            {**domain, "datasets": [absolute(p) for p in domain["datasets"]]}
            if isinstance(domain, dict) and isinstance(domain.get("datasets"), list)
            else domain
            for domain in fields["domains"]
        ]
    return fields
