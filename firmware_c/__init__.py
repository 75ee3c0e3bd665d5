"""pirlhfi.firmware_c: the C sources as package data (include/, src/, port/, Makefile).

This file exists so importlib.resources finds the C sources in an editable install too.
"""
