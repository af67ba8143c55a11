"""teleoperators layer (see PRODUCT.md layout)."""
