"""Robot templates shipped with uniact-adapt (data only: one folder per template)."""
