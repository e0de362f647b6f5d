"""The head config of a robot workspace (`head.yaml`): which head decodes u* into actions, and what it sees."""

from __future__ import annotations

from typing import Literal

import pydantic

from uniact_adapt.config import StrictModel

# How the MLP head turns the vision tokens (views × tokens × 512) into its input vector:
# - mean (official): the mean over every token of every view, 512-d;
# - view_mean: each view's mean, concatenated, so views are not blended (views × 512);
# - grid: each view's tokens as a 3×3 grid (uniact-mini's own; the official backbone's 7×7 is
#   average-pooled to it), concatenated, so where a thing is in each view survives (views × 9 × 512).
VisionPooling = Literal["mean", "view_mean", "grid"]
# head.yaml's `type`: each is a Head class registered under that name (heads.mlp, heads.act), with
# its own section below (`mlp:`, `act:`).
HeadType = Literal["mlp", "act"]


class MLPHeadConfig(StrictModel):
    """Official UniAct MLP head: pooled vision tokens ⊕ u* (⊕ proprio) → hidden layers → (chunk, action_dim)."""

    hidden_sizes: list[pydantic.PositiveInt] = [112]
    vision_pooling: VisionPooling = "mean"


class ACTHeadConfig(StrictModel):
    """UniAct's ACT decoder: a transformer over vision tokens, a u* token and a proprio token."""

    d_model: pydantic.PositiveInt = 512
    n_heads: pydantic.PositiveInt = 8
    encoder_layers: pydantic.PositiveInt = 4
    decoder_layers: pydantic.PositiveInt = 2
    feedforward: pydantic.PositiveInt = 2048
    dropout: float = pydantic.Field(0.0, ge=0.0, lt=1.0)
    # The original ACT's CVAE latent; UniAct's decoder has none, so it is off by default.
    use_cvae: bool = False
    kl_weight: float = pydantic.Field(10.0, ge=0.0)
    # Size of the CVAE latent z (original ACT: 32); unused without use_cvae.
    latent_dim: pydantic.PositiveInt = 32

    @pydantic.model_validator(mode="after")
    def _heads_divide_width(self) -> ACTHeadConfig:
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by n_heads {self.n_heads}")
        return self


ExecutionMode = Literal["replan", "open_loop", "ensemble"]
EXECUTION_FIELDS = ("execution", "ensemble_decay")
# head.yaml's `vision_backbone`, what `train` does unless told otherwise (--train-vision-backbone,
# --frozen-vision-backbone): `frozen` reads the extractor's backbone features, cached once; `trained`
# trains a copy of the backbone with the head, on augmented images (the official recipe: slower,
# and on AIRBOT stack_cube 72% against 10% with clutter, docs/results.md). The checkpoint records
# which one a head was trained with, so this is a training default, not part of what a head is.
VisionBackbone = Literal["frozen", "trained"]
TRAINING_DEFAULT_FIELDS = ("vision_backbone",)
# `new-robot --mlp-recipe`: which MLP head head.yaml starts from.
# - closed_loop (default): what measured best in closed loop on AIRBOT stack_cube
#   (docs/training.md, head recipes): every camera and proprio in, a 512-512 MLP, 16-step chunks
#   executed with temporal ensembling, and its vision backbone trained with it.
# - paper: the official UniAct MLP head (primary camera only, no proprio, one hidden layer of 112,
#   4-step chunks, re-plan every step), the layout of the released heads.
MLP_RECIPES = ("closed_loop", "paper")


class HeadConfig(StrictModel):
    """What a head is and which inputs it uses. Cameras are names from the robot spec."""

    type: HeadType = "mlp"
    # Action chunk: the current action plus chunk_length - 1 future ones (official: 4).
    chunk_length: pydantic.PositiveInt = 4
    # Camera given to the extractor (the VLM sees only this one, as in the official model).
    extractor_camera: str = "primary"
    # Cameras given to the shared vision backbone, in this order.
    backbone_cameras: list[str] = ["primary"]
    use_proprio: bool = False
    # Huber loss threshold on normalized actions (official: 0.1).
    huber_delta: pydantic.PositiveFloat = 0.1
    mlp: MLPHeadConfig = MLPHeadConfig()
    act: ACTHeadConfig = ACTHeadConfig()
    # How `eval` and `Policy` execute the chunks unless told otherwise; unset: ensemble for ACT
    # heads, replan (the official MLP execution) for MLP heads.
    execution: ExecutionMode | None = None
    # Temporal ensembling's weights exp(-ensemble_decay * i), i = 0 for the oldest prediction that
    # covers the step. ACT's 0.01 averages a 16-step chunk's predictions almost uniformly; larger
    # values trust the older predictions more.
    ensemble_decay: float = pydantic.Field(0.01, ge=0.0)
    vision_backbone: VisionBackbone = "frozen"

    def trained_fields(self) -> dict:
        """head.yaml as a trained head depends on it: the execution fields are the policy's, so
        changing them needs no new training, and the backbone default is recorded as a training setting."""
        return self.model_dump(mode="json", exclude={*EXECUTION_FIELDS, *TRAINING_DEFAULT_FIELDS})

    @property
    def cameras(self) -> list[str]:
        """Every camera the head needs, the extractor's first."""
        return list(dict.fromkeys([self.extractor_camera, *self.backbone_cameras]))

    @property
    def default_execution(self) -> str:
        return self.execution or ("ensemble" if self.type == "act" else "replan")

    @pydantic.field_validator("backbone_cameras")
    @classmethod
    def _cameras_unique(cls, cameras: list[str]) -> list[str]:
        if not cameras:
            raise ValueError("at least one camera is needed")
        if len(set(cameras)) != len(cameras):
            raise ValueError("a camera is listed twice")
        return cameras

    @classmethod
    def default_for(cls, head_type: str, cameras: list[str], primary: str, mlp_recipe: str = "closed_loop") -> HeadConfig:
        """ACT as the official recipe (every camera and proprio), with the closed-loop MLP's 16-step
        chunks (with the official 4, ensembled, the CPU-size ACT stalled on bimanual `transport_pen`
        and scored 0/50 on AIRBOT `stack_cube` hard), each executed whole: open loop, the bimanual
        `transport_pen` head scored 40% (20/50) against 6% with ACT's temporal ensembling (research/log.md,
        bimanual ACT). MLP per `mlp_recipe` (MLP_RECIPES)."""
        if head_type == "act":
            return cls(
                type="act",
                chunk_length=16,
                extractor_camera=primary,
                backbone_cameras=list(cameras),
                use_proprio=True,
                execution="open_loop",
            )
        if mlp_recipe == "paper":
            return cls(type="mlp", extractor_camera=primary, backbone_cameras=[primary], use_proprio=False)
        if mlp_recipe != "closed_loop":
            raise ValueError(f"unknown MLP recipe {mlp_recipe!r}; valid: {', '.join(MLP_RECIPES)}")
        return cls(
            type="mlp",
            chunk_length=16,
            extractor_camera=primary,
            backbone_cameras=list(cameras),
            use_proprio=True,
            mlp=MLPHeadConfig(hidden_sizes=[512, 512]),
            execution="ensemble",
            vision_backbone="trained",
        )
