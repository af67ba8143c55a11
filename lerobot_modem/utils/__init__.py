"""Small shared helpers (benchmark timing, feature builders)."""
