"""control layer (see PRODUCT.md layout)."""
