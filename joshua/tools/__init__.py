"""Developer tools run as `python -m joshua.tools.<name>`: fixture builders for tests, benches and
first runs (`tiny_smolvla`: SmolVLA checkpoints built offline). They sit above `models` and beside
`ros` in the layers (docs/architecture.md); nothing in `joshua` imports them."""
