"""The `uniact-adapt` command line: thin wrappers over library functions."""
