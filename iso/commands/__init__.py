"""The ``iso`` subcommands, one module each with ``register(subparsers)`` (:mod:`iso.cli` lists them), thin over the
library: parse the arguments, call the library's actions, write and print. Owns only the command line: argument
helpers (:mod:`~iso.commands.options`), the misfit refusal (:mod:`~iso.commands.results`). May import every stage
below it (down to :mod:`iso.report`); a command never imports another command's module (docs/DESIGN.md)."""
