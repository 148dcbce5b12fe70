"""The built-in policies (``--policy`` aliases in ``sos_bench.policies.ALIASES``) and the weights
of the trained ones (``weights/``, package data). Written against the public plugin API only, as
a user would write theirs; see README.md here."""
