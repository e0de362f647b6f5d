"""Decoder heads: u* + vision tokens (+ proprio) → a chunk of robot actions, sized by the head config.

Kept free of imports: `heads.config` is read by light commands that should not load torch.
`heads.checkpoint` builds, saves and loads heads; `heads.mlp` / `heads.act` are the two kinds;
`heads.official` loads the released UniAct MLP heads.
"""
