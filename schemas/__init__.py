"""Typed records: stage and preset configs, scene parameters, artifact table schemas."""
