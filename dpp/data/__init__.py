"""Package data: the public deceptive path planning benchmark (``drl/``, MIT, see ``drl/LICENSE``)."""
