"""Head training: demos, feature cache, normalization-aware trainer, resumable state."""
