"""Pretraining the embedded uniact-mini on multi-embodiment data: recipe, frame stores, trainer, model card and shipping."""
