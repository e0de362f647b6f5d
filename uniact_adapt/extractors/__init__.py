"""Universal-action extractors: the official UniAct-0.5B and the embedded model, behind one interface."""
