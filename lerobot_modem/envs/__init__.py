"""envs layer (see PRODUCT.md layout)."""
