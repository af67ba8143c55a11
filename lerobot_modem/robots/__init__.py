"""robots layer (see PRODUCT.md layout)."""
