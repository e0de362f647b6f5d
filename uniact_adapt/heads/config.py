"""The head config of a robot workspace (`head.yaml`): which head decodes u* into actions, and what it sees."""

from __future__ import annotations

from typing import Literal

import pydantic

from uniact_adapt.config import StrictModel


class MLPHeadConfig(StrictModel):
    """Official UniAct MLP head: mean-pooled vision tokens ⊕ u* → hidden layers → (chunk, action_dim)."""

    hidden_sizes: list[pydantic.PositiveInt] = [112]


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
    def _heads_divide_width(self) -> "ACTHeadConfig":
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} is not divisible by n_heads {self.n_heads}")
        return self


class HeadConfig(StrictModel):
    """What a head is and which inputs it uses. Cameras are names from the robot spec."""

    type: Literal["mlp", "act"] = "mlp"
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

    @pydantic.field_validator("backbone_cameras")
    @classmethod
    def _cameras_unique(cls, cameras: list[str]) -> list[str]:
        if not cameras:
            raise ValueError("at least one camera is needed")
        if len(set(cameras)) != len(cameras):
            raise ValueError("a camera is listed twice")
        return cameras

    @classmethod
    def default_for(cls, head_type: str, cameras: list[str], primary: str) -> "HeadConfig":
        """Defaults as the official recipes use them: MLP sees the primary camera and no proprio;
        ACT sees every camera and proprio."""
        if head_type == "act":
            return cls(type="act", extractor_camera=primary, backbone_cameras=list(cameras), use_proprio=True)
        return cls(type="mlp", extractor_camera=primary, backbone_cameras=[primary], use_proprio=False)
