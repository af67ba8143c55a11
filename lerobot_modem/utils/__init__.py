"""Small shared helpers (benchmark timing, feature builders, native-bf16 detection)."""
