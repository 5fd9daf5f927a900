"""``mergeproof.verify`` (see ``mergeproof/__init__.py`` for the layout)."""

# Imported as a top-level ``verify`` (from a checkout's root, say), its modules would load a
# second time beside mergeproof.verify's, with their own classes; refuse that name.
if __name__ != "mergeproof.verify":
    raise ImportError(f"import mergeproof.verify, not {__name__}")
