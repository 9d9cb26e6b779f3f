"""Prefect flows: one per factory stage, and ``factory`` chaining them."""
