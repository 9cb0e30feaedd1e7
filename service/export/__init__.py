"""Exporting a shell with its I/O: core's files, the independent knitout-interpreter check and
the Shima DAT conversion (separate processes), and the zip bundle. Used by the API and the CLI.

``knitcheck`` (run programs on knitout-interpreter) -> ``datconvert`` (knitout-to-dat in its own
environment) -> ``bundle`` (the front door: ``export_shell``, ``zip_bundle``).
"""
