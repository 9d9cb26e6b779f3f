"""Prefect tasks: thin wrappers that call ``opt2vla`` and read and write artifacts through ``storage``."""
