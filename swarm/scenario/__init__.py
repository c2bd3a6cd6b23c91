"""Scenario files: the spec types, the validating TOML loader, group generators and overrides."""
