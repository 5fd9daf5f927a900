"""The trusted core: the only code that can mint a `proved` (see README, Trusted core)."""
