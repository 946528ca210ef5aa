"""The commands of `omase` (omase.cli builds the parser and dispatches), one module per family."""
