"""The repository's benchmarks, one module each, run from the repository root as
`python -m benchmarks.NAME` (docs/benchmarks.md); repo tools, not part of the installed library
(pyproject.toml does not list this package)."""
