"""The `airobots` command line: parse, wire, print; no logic."""
