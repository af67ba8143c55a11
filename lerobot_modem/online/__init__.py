"""online layer (see PRODUCT.md layout)."""
