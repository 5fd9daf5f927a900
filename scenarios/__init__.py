"""``mergeproof.scenarios`` (see ``mergeproof/__init__.py`` for the layout)."""

# Imported as a top-level ``scenarios`` (from a checkout's root, say), its modules would load a
# second time beside mergeproof.scenarios's, with their own classes; refuse that name.
if __name__ != "mergeproof.scenarios":
    raise ImportError(f"import mergeproof.scenarios, not {__name__}")
