"""Built-in scenes (TOML files found by name by ``warpfilm.scene``)."""
