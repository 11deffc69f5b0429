"""Command-line entry points (console scripts declared in ``pyproject.toml``).

Each module holds one command with a ``main(argv=None) -> int``: ``canm``
(``nlsysid-canm``: the Δ0 table and the interpretation search). Library code stays free
of argument parsing; the commands only parse, call the library and print or write.
"""
