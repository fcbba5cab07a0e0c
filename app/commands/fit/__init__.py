"""`treasurehunt fit`: `command` builds its parser and reads stored sessions; `logs` reads the log files;
one module (or package) per analysis: `passive`, `money`, `lag`, `fog`."""

from app.commands.fit.command import add_parser

__all__ = ["add_parser"]
