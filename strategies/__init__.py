"""``mergeproof.strategies`` (see ``mergeproof/__init__.py`` for the layout)."""

# Imported as a top-level ``strategies`` (from a checkout's root, say), its modules would load a
# second time beside mergeproof.strategies's, with their own classes; refuse that name.
if __name__ != "mergeproof.strategies":
    raise ImportError(f"import mergeproof.strategies, not {__name__}")
