"""uniact-adapt: adapt a pretrained UniAct model to a new robot.

`Policy` (the deployable policy) is imported lazily so that light commands never load torch.
"""


def __getattr__(name: str):
    if name == "Policy":
        from uniact_adapt.policy import Policy

        return Policy
    raise AttributeError(name)


__all__ = ["Policy"]
