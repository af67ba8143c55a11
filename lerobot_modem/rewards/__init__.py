"""rewards layer (see PRODUCT.md layout)."""
